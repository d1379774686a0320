"""`geosync pipeline --out`: one 5 cm/s burn in the scenario gives one ``maneuvers.csv`` row.

The command runs as a user runs it (sim_sensor_node, estimator_node, propagator_node as
child processes): one GEO object, two-body truth, three nights, an in-track burn of 5 cm/s
between nights 2 and 3. The estimator fits nights 1-2, tests night 3 against that estimate,
detects the burn and publishes a ``ManeuverEvent``, which the command writes. (Burn-free
runs writing a header-only ``maneuvers.csv``: test_pipeline_association.)
"""

from __future__ import annotations

import csv
import subprocess

import pytest
from geosync_bringup.pipeline_outputs import MANEUVER_COLUMNS
from pipeline_support import TWOBODY, pipeline_params, write_yaml

from geosync_propagator.core.timescales import Epoch
from geosync_propagator.graph import node_command

BURN_UTC = "2005-07-03T20:00:00Z"  # between the second and third nights at AMOS
DV_RIC = [0.0, 0.05, 0.0]  # m/s
SCENARIO = {
    "objects": [{"id": "GEO-150W", "a_m": 42164000.0, "e": 0.0004, "i_deg": 1.2,
                 "raan_deg": 263.923, "argp_deg": 189.3889, "mean_anomaly_deg": 33.5,
                 "forces": "twobody",
                 "maneuvers": [{"utc": BURN_UTC, "dv_ric_mps": DV_RIC}]}],
    "schedule": {"cadence_s": 300.0, "nights": 3},
    "noise": {"seed": 7},
}
#: Per-axis bound on the Δv error in units of its sigma: 5 sigma of a normal marginal is
#: exceeded with probability 5.7e-7 (three axes: < 2e-6), whatever the correlations.
DV_SIGMAS = 5.0


@pytest.mark.slow
def test_a_burn_gives_one_maneuver_row_bracketing_the_truth(tmp_path, ros_domain):
    params = pipeline_params(tmp_path / "params.yaml", estimator=TWOBODY, propagator=TWOBODY)
    out = tmp_path / "out"
    result = subprocess.run([node_command("geosync")[0], "pipeline", "--params", str(params),
                             "--scenario", str(write_yaml(tmp_path / "burn.yaml", SCENARIO)),
                             "--out", str(out)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "geosync pipeline: 1 maneuver(s)\n" in result.stdout, result.stdout
    with (out / "maneuvers.csv").open(encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        assert reader.fieldnames == MANEUVER_COLUMNS
        (row,) = list(reader)
    assert row["object_id"] == "GEO-150W"
    burn = Epoch.from_utc_iso(BURN_UTC)

    def since_burn(column: str) -> float:
        return Epoch.from_utc_iso(row[column]) - burn

    # The burn fell between the nights, and [burn_epoch_min, burn_epoch_max] is the 99 %
    # interval of the burn epoch (ManeuverEvent.msg): with this fixed seed the test is
    # deterministic; one noise draw in a hundred would put the truth outside.
    assert since_burn("last_pre_burn_utc") < 0.0 < since_burn("first_post_burn_utc"), row
    assert since_burn("burn_epoch_min_utc") <= 0.0 <= since_burn("burn_epoch_max_utc"), row
    for axis, true_dv in zip("ric", DV_RIC, strict=True):
        error = float(row[f"dv_{axis}_mps"]) - true_dv
        sigma = float(row[f"sigma_dv_{axis}_mps"])
        if sigma == 0.0:  # a component the chosen stationkeeping hypothesis fixes at 0
            # (maneuver_burn_direction "auto": in-track alone here): right only if it is 0
            assert float(row[f"dv_{axis}_mps"]) == 0.0 == true_dv, row
        else:
            assert abs(error) < DV_SIGMAS * sigma, row
