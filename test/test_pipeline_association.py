"""`geosync pipeline` with data association: a labelled run's estimates are the catalogue of
the next nights' unlabelled, cluttered run, whose every tracklet is identified.

Run 1 simulates three GEO objects (two-body truth) labelled for two nights, ``--out A``.
Run 2 simulates the same objects' next two nights unlabelled (empty object ids, Tracklets
only) with star clutter, ``--catalogue A/estimates.csv --out B``: the association node comes
up by itself (the scenario is unlabelled), correlates each tracklet with the catalogue
published from A, forwards the assigned ones to the estimator, which continues each object
from its run-1 estimate as the a priori. Both commands run as a user runs them (child
processes, real nodes, real DDS). The truth of run 2 (which object, or clutter, is behind
each tracklet) comes from the same deterministic simulation the sensor node runs
(:func:`simulate` of the same scenario: the tracklet ids are ``<site>-<n>`` in time order).
"""

from __future__ import annotations

import copy
import csv
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from geosync_bringup.pipeline_outputs import (
    ASSOCIATION_COLUMNS,
    ESTIMATE_COLUMNS,
    MANEUVER_COLUMNS,
)
from pipeline_support import DATA_DIR, TWOBODY, pipeline_params, write_yaml
from scipy.stats import chi2

from geosync_propagator.graph import node_command
from geosync_sim_sensor.core.detections import CLUTTER
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

CLUSTER = yaml.safe_load((DATA_DIR / "geo_cluster_scenario.yaml").read_text(encoding="utf-8"))
#: Three of the suite's cluster objects (5 deg apart), 30-min tracks (6 observations 300 s
#: apart) every 90 min, AMOS, two nights from the objects' epoch (2005-07-02).
FIRST = {"objects": CLUSTER["objects"][:3],
         "schedule": {"cadence_s": 300.0, "track_s": 1800.0, "track_gap_s": 3600.0},
         "noise": {"seed": 5}}
#: The next two nights, unlabelled, with 0.5 star tracklets per observing hour (~10 h of
#: observing: ~5 expected; seed 5 gives 2, checked below so that the test cannot pass empty).
NEXT = copy.deepcopy(FIRST)
NEXT["schedule"]["start"] = "2005-07-04T00:00:00Z"
NEXT["detections"] = {"labelled": False, "false_per_hour": 0.5}
#: idle_flush 1 s (wall) instead of 5: the end of the replay is seen sooner.
ASSOCIATION = {**TWOBODY, "idle_flush": 1.0}
TIMEOUT_S = 300


def _pipeline(params: Path, *args: str) -> str:
    """Run ``geosync pipeline``; assert exit 0; return what it printed."""
    result = subprocess.run([node_command("geosync")[0], "pipeline", "--params", str(params),
                             *args], capture_output=True, text=True, timeout=TIMEOUT_S)
    assert result.returncode == 0, result.stdout + result.stderr
    return result.stdout


def _rows(path: Path, columns: list[str]) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        assert reader.fieldnames == columns, reader.fieldnames
        return list(reader)


@pytest.mark.slow
def test_unlabelled_nights_are_identified_against_the_previous_run(tmp_path, ros_domain):
    params = pipeline_params(tmp_path / "params.yaml", estimator=TWOBODY, propagator=TWOBODY,
                             association=ASSOCIATION)
    first, out_a = write_yaml(tmp_path / "first.yaml", FIRST), tmp_path / "A"
    printed = _pipeline(params, "--scenario", str(first), "--out", str(out_a))
    assert "; association: " not in printed  # labelled: no association node
    catalogue = _rows(out_a / "estimates.csv", ESTIMATE_COLUMNS)
    assert sorted(r["object_id"] for r in catalogue) == sorted(o["id"] for o in FIRST["objects"])
    assert _rows(out_a / "maneuvers.csv", MANEUVER_COLUMNS) == []  # no burn: header only
    assert _rows(out_a / "associations.csv", ASSOCIATION_COLUMNS) == []

    sim = simulate(scenario_from_dict(NEXT))
    truth = sim.detection_truth  # tracklet id -> object id or CLUTTER
    clutter = {t for t, obj in truth.items() if obj == CLUTTER}
    assert clutter and len(clutter) < len(truth)  # both kinds present: nothing passes empty
    nxt, out_b = write_yaml(tmp_path / "next.yaml", NEXT), tmp_path / "B"
    printed = _pipeline(params, "--scenario", str(nxt), "--catalogue",
                        str(out_a / "estimates.csv"), "--out", str(out_b))

    total = len(sim.observations)
    forwarded = sum(len(t.observations) for t in sim.tracklets
                    if truth[t.tracklet_id] != CLUTTER)
    assert (f"observations: {total} to publish, {total} published, received by /estimator "
            f"{forwarded}; association: {len(truth)} of {len(truth)} tracklets received, "
            f"{len(truth) - len(clutter)} assigned ({forwarded} observations forwarded)"
            in printed), printed
    assert "0 rejected, 0 failed, 0 pending" in printed and "none lost" in printed, printed
    rows = _rows(out_b / "associations.csv", ASSOCIATION_COLUMNS)
    decided = {row["tracklet_id"]: row for row in rows}
    assert len(decided) == len(rows) and set(decided) == set(truth)  # each once, none missed
    for tracklet, obj in truth.items():
        row = decided[tracklet]
        if obj == CLUTTER:  # left new, or judged clutter: never an object
            assert row["decision"] in ("new", "clutter") and row["object_id"] == "", row
        else:
            assert (row["decision"], row["object_id"]) == ("assigned", obj), row
            assert float(row["statistic"]) <= float(row["gate"]), row

    previous = {r["object_id"]: int(r["epoch_ns"]) for r in catalogue}
    estimates = _rows(out_b / "estimates.csv", ESTIMATE_COLUMNS)
    assert sorted(r["object_id"] for r in estimates) == sorted(o["id"] for o in NEXT["objects"])
    # 99.9999 % of a chi-square with 6 dof: the squared Mahalanobis distance of a consistent
    # estimate (covariance from the fit) from the truth; a single test per object, so a
    # false failure has probability 3e-6.
    gate = chi2.ppf(1.0 - 1e-6, 6)
    for row in estimates:
        assert row["converged"] == "True" and row["apriori_weighted"] == "True", row
        assert row["initial_guess"] == "previous estimate", row
        epoch_ns = int(row["epoch_ns"])
        assert epoch_ns > previous[row["object_id"]], row  # a new estimate, not the prior
        trajectory = sim.truth[row["object_id"]]
        true_state = trajectory.states[trajectory.index(np.array([epoch_ns]))[0]]
        state = np.array([float(row[k]) for k in ("x", "y", "z", "vx", "vy", "vz")])
        covariance = np.array(row["covariance_cartesian"].split(), float).reshape(6, 6)
        residual = state - true_state
        assert residual @ np.linalg.solve(covariance, residual) < gate, row
