"""A human-readable summary of a read bag, as ``geosync bag-info`` prints it."""

from __future__ import annotations

from geosync_propagator.core.constants import NANOSECONDS_PER_SECOND
from geosync_sim_sensor.core.bag_io.contents import BagContents
from geosync_sim_sensor.core.bag_io.definitions import _iso


def format_bag_info(contents: BagContents) -> str:
    """Return a human-readable summary: files, topics, counts, time span and integrity."""
    lines = [f"bag:        {contents.path}",
             f"storage:    {contents.storage} ({', '.join(f.name for f in contents.files)})"]
    if contents.start_ns is not None and contents.end_ns is not None:
        span = (contents.end_ns - contents.start_ns) / NANOSECONDS_PER_SECOND
        lines += [f"start:      {_iso(contents.start_ns)} UTC",
                  f"end:        {_iso(contents.end_ns)} UTC",
                  f"duration:   {span:.3f} s ({span / 3600.0:.3f} h)"]
    expected = "" if contents.expected_count is None else f" (metadata: {contents.expected_count})"
    lines.append(f"messages:   {len(contents.messages)}{expected}")
    lines.append("topics:")
    for summary in contents.topics.values():
        qos = ", ".join(f"{q.reliability}/{q.durability}/depth {q.depth}"
                        for q in summary.offered_qos) or "no QoS recorded"
        lines.append(f"  {summary.name}  {summary.msgtype}  {summary.count} msgs  [{qos}]")
    if contents.observations:
        carried = sum(len(t.observations) for t in contents.tracklets)
        lines.append(f"observations: {len(contents.observations)} ({carried} in "
                     f"{len(contents.tracklets)} tracklets)")
        objects = sorted({o.object_id for o in contents.observations})
        lines.append(f"objects:    {', '.join(objects)}")
    if contents.sites:
        lines.append(f"sites:      {', '.join(s.site_id for s in contents.sites)}")
    if not contents.issues:
        lines.append("integrity:  OK")
    else:
        verdict = "DAMAGED" if not contents.intact else "OK (with notes)"
        lines.append(f"integrity:  {verdict}, {len(contents.messages)} intact messages")
        lines += [f"  - {issue}" for issue in contents.issues]
    return "\n".join(lines)
