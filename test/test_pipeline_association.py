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
import os
import re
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
from geosync_sim_sensor.core.bag_io import write_bag
from geosync_sim_sensor.core.detections import CLUTTER
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import Simulation, simulate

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


def _start(params: Path, *args: str, domain_id: int | None = None) -> subprocess.Popen:
    """Start ``geosync pipeline`` (in ``domain_id``, else the test's domain)."""
    env = {**os.environ, **({} if domain_id is None else {"ROS_DOMAIN_ID": str(domain_id)})}
    return subprocess.Popen([node_command("geosync")[0], "pipeline", "--params", str(params),
                             *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=env)


def _finish(run: subprocess.Popen) -> str:
    """Wait for a run; assert exit 0; return what it printed."""
    printed, _ = run.communicate(timeout=TIMEOUT_S)
    assert run.returncode == 0, printed
    return printed


def _rows(path: Path, columns: list[str]) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        assert reader.fieldnames == columns, reader.fieldnames
        return list(reader)


@pytest.mark.slow
def test_unlabelled_nights_are_identified_against_the_previous_run(tmp_path, ros_domain,
                                                                    second_ros_domain):
    params = pipeline_params(tmp_path / "params.yaml", estimator=TWOBODY, propagator=TWOBODY,
                             association=ASSOCIATION)
    first, out_a = write_yaml(tmp_path / "first.yaml", FIRST), tmp_path / "A"
    printed = _finish(_start(params, "--scenario", str(first), "--out", str(out_a)))
    assert "; association: " not in printed  # labelled: no association node
    catalogue = _rows(out_a / "estimates.csv", ESTIMATE_COLUMNS)
    assert sorted(r["object_id"] for r in catalogue) == sorted(o["id"] for o in FIRST["objects"])
    assert _rows(out_a / "maneuvers.csv", MANEUVER_COLUMNS) == []  # no burn: header only
    assert _rows(out_a / "associations.csv", ASSOCIATION_COLUMNS) == []

    sim = simulate(scenario_from_dict(NEXT))
    truth = sim.detection_truth  # tracklet id -> object id or CLUTTER
    clutter = {t for t, obj in truth.items() if obj == CLUTTER}
    assert clutter and len(clutter) < len(truth)  # both kinds present: nothing passes empty
    # The same nights twice, side by side in two domains: simulated by the sensor node (the
    # association node comes up by itself: the scenario is unlabelled), and replayed from a
    # bag of the same tracklets with --associate into two estimator shards.
    bag = write_bag(tmp_path / "bag", (), sim.sites, tracklets=sim.tracklets)
    given = ("--catalogue", str(out_a / "estimates.csv"))
    runs = []
    try:
        runs.append(_start(params, "--scenario", str(write_yaml(tmp_path / "next.yaml", NEXT)),
                           *given, "--out", str(tmp_path / "B")))
        runs.append(_start(params, "--bag", str(bag), "--associate", "--shards", "2", *given,
                           "--out", str(tmp_path / "C"), domain_id=second_ros_domain))
        printed, printed_bag = (_finish(run) for run in runs)
    finally:
        for run in runs:
            if run.poll() is None:
                run.kill()

    previous = {r["object_id"]: int(r["epoch_ns"]) for r in catalogue}
    decisions, estimates, raced = {}, {}, {}
    for out, text, estimators in ((tmp_path / "B", printed, ["/estimator"]),
                                  (tmp_path / "C", printed_bag,
                                   ["/shard0/estimator", "/shard1/estimator"])):
        decisions[out.name], estimates[out.name], raced[out.name] = _check_run(
            out, text, estimators, sim, previous)
    # The same decisions from the bag (the shards are downstream). The statistics are not
    # compared: the batches (cut by wall time) may differ, and with them the prediction grid
    # the candidates are interpolated on.
    common = decisions["B"].keys() & decisions["C"].keys()
    assert {t: decisions["B"][t] for t in common} == {t: decisions["C"][t] for t in common}
    # Exactly equal: each object's forwarded tracklets are the same, in the same time order,
    # and its fit a deterministic function of them and of the same prior.
    assert estimates["B"] == estimates["C"]


def _raced(out: Path) -> set[str]:
    """Tracklets the association node rejected as of an unknown site (see _check_run)."""
    log = (out / "logs" / "association.log").read_text(encoding="utf-8")
    return set(re.findall(r"rejected tracklet '([^']+)': unknown_site", log))


def _check_run(out: Path, printed: str, estimators: list[str], sim: Simulation,
               previous: dict[str, int]) -> tuple[dict, list, set[str]]:
    """Check one run of the unlabelled nights; return its decisions, estimates and raced.

    At rate 0 a site and its first tracklets arrive together: the association node holds a
    tracklet of a not yet known site (site_grace) instead of rejecting it, so nothing may be
    rejected here.
    """
    truth = sim.detection_truth  # tracklet id -> object id or CLUTTER
    raced = _raced(out)
    assert raced == set(), raced  # none rejected as of an unknown site
    assigned = [t for t in sim.tracklets
                if truth[t.tracklet_id] != CLUTTER and t.tracklet_id not in raced]
    forwarded = sum(len(t.observations) for t in assigned)
    total = len(sim.observations)
    received = ", ".join(f"{name} {forwarded}" for name in estimators)
    assert (f"observations: {total} to publish, {total} published, received by {received}; "
            f"association: {len(truth)} of {len(truth)} tracklets received, "
            f"{len(assigned)} assigned, 0 matched ({forwarded} observations forwarded)"
            in printed), printed
    rejected = f" (unknown_site {len(raced)})" if raced else ""
    assert f"{len(raced)} rejected{rejected}, 0 failed, 0 pending" in printed, printed
    assert "none lost" in printed, printed
    # no burn: no maneuver (the estimators test every new night)
    assert _rows(out / "maneuvers.csv", MANEUVER_COLUMNS) == []

    rows = _rows(out / "associations.csv", ASSOCIATION_COLUMNS)
    decided = {row["tracklet_id"]: row for row in rows}
    assert len(decided) == len(rows) and set(decided) == set(truth) - raced  # each once
    for tracklet, row in decided.items():
        if truth[tracklet] == CLUTTER:  # left new, or judged clutter: never an object
            assert row["decision"] in ("new", "clutter") and row["object_id"] == "", row
        else:
            assert (row["decision"], row["object_id"]) == ("assigned", truth[tracklet]), row
            assert float(row["statistic"]) <= float(row["gate"]), row

    estimates = sorted(_rows(out / "estimates.csv", ESTIMATE_COLUMNS),
                       key=lambda r: r["object_id"])
    assert [r["object_id"] for r in estimates] == sorted(o["id"] for o in NEXT["objects"])
    # 99.9999 % of a chi-square with 6 dof: the squared Mahalanobis distance of a consistent
    # estimate (covariance from the fit) from the truth; one test per object and run, so a
    # false failure has probability 6e-6.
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
    return {t: (r["decision"], r["object_id"]) for t, r in decided.items()}, estimates, raced
