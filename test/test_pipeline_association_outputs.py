"""The files of `geosync pipeline --out` for association and maneuvers, and `--catalogue`.

* an ``estimates.csv`` row read back as a catalogue entry gives the estimate's state,
  covariance, epoch and method bit for bit (floats written with ``repr``), each object's
  newest converged one, and an older file without the full state is refused;
* ``associations.csv`` keeps each tracklet's last decision, mapped as the contract says;
* ``maneuvers.csv`` from ``ManeuverEvent`` messages heard over DDS by the pipeline's
  supervisor from a peer node (the estimator's maneuver publication is tested with it):
  one row per burn, its highest revision.
"""

from __future__ import annotations

import copy
import csv
import math

import pytest
from geosync_bringup.pipeline_outputs import (
    ASSOCIATION_COLUMNS,
    MANEUVER_COLUMNS,
    CatalogueError,
    is_catalogue_entry,
    read_catalogue,
    write_associations,
    write_estimates,
    write_maneuvers,
)
from geosync_bringup.pipeline_supervisor import FitRecord, Supervisor

from geosync_msgs.msg import Association, ManeuverEvent, OrbitEstimate
from geosync_propagator.conversions import stamp_from_epoch
from geosync_propagator.core.timescales import Epoch
from geosync_propagator.ros_common import LATCHED_QOS, MANEUVERS_TOPIC

EPOCH = Epoch.from_utc_iso("2005-07-03T14:00:00.123456789Z")


def _estimate(object_id: str, hours: float, converged: bool = True) -> OrbitEstimate:
    """A fit-like estimate ``hours`` after EPOCH with a state and covariance of odd digits."""
    msg = OrbitEstimate(object_id=object_id, method="hybrid", converged=converged,
                        status=OrbitEstimate.STATUS_OK if converged
                        else OrbitEstimate.STATUS_DIVERGED)
    msg.header.stamp = stamp_from_epoch(EPOCH + 3600.0 * hours)
    msg.header.frame_id = "gcrf"
    msg.window_start = stamp_from_epoch(EPOCH - 86_400.0)
    msg.cartesian.header = msg.header  # as the estimator fills it
    c = msg.cartesian
    c.position.x, c.position.y, c.position.z = 4.2e7 / 3.0, -1.2e7 / 7.0, 3.6e4 / 11.0
    c.velocity.x, c.velocity.y, c.velocity.z = 880.0 / 3.0, 2945.0 / 7.0, 0.5 / 13.0
    msg.covariance_cartesian = [(1.0 + hours) / (1 + i + j) for i in range(6) for j in range(6)]
    return msg


def test_an_estimates_file_is_a_catalogue(tmp_path):
    older, newer = _estimate("GEO-1", 0.0), _estimate("GEO-1", 24.0)
    diverged = _estimate("GEO-1", 48.0, converged=False)  # newest, but not converged
    other = _estimate("GEO-2", 1.0)
    path = write_estimates(tmp_path / "estimates.csv",
                           [FitRecord(m, 0.0) for m in (older, newer, diverged, other)])
    entries = read_catalogue(path)
    assert [e.object_id for e in entries] == ["GEO-1", "GEO-2"]
    for entry, source in zip(entries, (newer, other), strict=True):
        assert entry.header.stamp == source.header.stamp  # ns exact (epoch_ns column)
        assert entry.cartesian == source.cartesian  # repr round trip: bit for bit
        assert list(entry.covariance_cartesian) == list(source.covariance_cartesian)
        assert entry.method == source.method and entry.converged
        assert is_catalogue_entry(entry) and not is_catalogue_entry(source)

    with path.open(encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    old_format = tmp_path / "old.csv"  # the columns before issue 12: no covariance, no epoch_ns
    with old_format.open("w", newline="", encoding="utf-8") as handle:
        csv.writer(handle).writerows(row[:19] for row in rows)
    with pytest.raises(CatalogueError, match="lacks the columns"):
        read_catalogue(old_format)


def _decision(tracklet: str, decision: str, object_id: str = "") -> Association:
    msg = Association(tracklet_id=tracklet, site_id="AMOS", decision=decision,
                      object_id=object_id, statistic=3.5, dof=4, gate=18.47,
                      runner_up_statistic=math.nan)
    msg.tracklet_stamp = stamp_from_epoch(EPOCH)
    return msg


def test_associations_keep_each_tracklets_last_decision(tmp_path):
    messages = [_decision("AMOS-1", Association.ASSIGNED, "GEO-1"),
                _decision("AMOS-2", Association.NEW), _decision("AMOS-3", Association.NEW),
                _decision("AMOS-4", Association.AMBIGUOUS, "GEO-2"),
                _decision("AMOS-5", Association.NEW), _decision("AMOS-6", Association.NEW),
                _decision("AMOS-2", Association.INITIATED, "NEW-1"),
                _decision("AMOS-3", Association.CLUTTER),
                _decision("AMOS-6", Association.MATCHED, "GEO-2")]
    path = write_associations(tmp_path / "associations.csv", messages)
    with path.open(encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        assert reader.fieldnames == ASSOCIATION_COLUMNS
        rows = {row["tracklet_id"]: (row["decision"], row["object_id"]) for row in reader}
    assert rows == {"AMOS-1": ("assigned", "GEO-1"), "AMOS-2": ("new", "NEW-1"),
                    "AMOS-3": ("clutter", ""), "AMOS-4": ("ambiguous", "GEO-2"),
                    "AMOS-5": ("new", ""), "AMOS-6": ("assigned", "GEO-2")}
    with pytest.raises(ValueError, match="unknown decision"):
        write_associations(tmp_path / "bad.csv", [_decision("AMOS-9", "MAYBE")])


def test_maneuver_events_heard_over_dds_are_written(tmp_path, ros_context):
    import rclpy

    event = ManeuverEvent(object_id="GEO-1", residual_chi2=812.5, residual_gate=95.25,
                          element_group=ManeuverEvent.EAST_WEST, burn_epoch_sigma=1800.0,
                          dv_ric=[0.001, 0.05, -0.002],
                          dv_covariance=[4e-6, 0, 0, 0, 9e-6, 0, 0, 0, 2.5e-5])
    times = {"header": 48.0, "last_pre_burn_stamp": 14.0, "first_post_burn_stamp": 38.0,
             "burn_epoch": 26.0, "burn_epoch_min": 22.0, "burn_epoch_max": 30.0}
    for name, hours in times.items():
        stamp = stamp_from_epoch(EPOCH + 3600.0 * hours)
        if name == "header":
            event.header.stamp = stamp
        else:
            setattr(event, name, stamp)
    # The burn refined once (revision 1 replaces 0; a revision 0 heard late does not), and a
    # second burn of another object at detection: two rows.
    refined = copy.deepcopy(event)
    refined.revision, refined.dv_ric = 1, [0.001, 0.049, -0.002]
    other = copy.deepcopy(event)
    other.object_id = "GEO-2"
    peer = rclpy.create_node("maneuver_peer", context=ros_context)
    supervisor = Supervisor(ros_context, [""])
    try:
        publisher = peer.create_publisher(ManeuverEvent, MANEUVERS_TOPIC, LATCHED_QOS)
        for msg in (event, refined, other, event):
            publisher.publish(msg)
        assert supervisor.spin_until(lambda: len(supervisor.maneuvers) == 4, 30.0)
        path = write_maneuvers(tmp_path / "maneuvers.csv", supervisor.maneuvers)
    finally:
        supervisor.close()
        peer.destroy_node()
    with path.open(encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        assert reader.fieldnames == MANEUVER_COLUMNS
        row, second = list(reader)
    assert (second["object_id"], second["revision"]) == ("GEO-2", "0")

    def utc(hours: float) -> str:
        return (EPOCH + 3600.0 * hours).utc_iso(6)

    assert row == {
        "object_id": "GEO-1", "last_pre_burn_utc": utc(14.0), "first_post_burn_utc": utc(38.0),
        "burn_epoch_utc": utc(26.0), "burn_epoch_sigma_s": "1800.0",
        "burn_epoch_min_utc": utc(22.0), "burn_epoch_max_utc": utc(30.0),
        "dv_r_mps": "0.001", "dv_i_mps": "0.049", "dv_c_mps": "-0.002",
        # the sigmas are the square roots of the covariance diagonal (the same float op)
        "sigma_dv_r_mps": repr(math.sqrt(4e-6)), "sigma_dv_i_mps": repr(math.sqrt(9e-6)),
        "sigma_dv_c_mps": repr(math.sqrt(2.5e-5)), "residual_chi2": "812.5",
        "residual_gate": "95.25", "element_group": "EAST_WEST", "detected_utc": utc(48.0),
        "revision": "1"}
