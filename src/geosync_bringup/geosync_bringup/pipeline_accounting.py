"""End-to-end observation accounting of ``geosync pipeline`` (see its module docstring).

Without association every estimator must receive exactly the observations the source had to
publish (:class:`Account`). With association (:class:`AssociationAccount`) the source's
tracklets go to the association node, which forwards the assigned ones, and later the NEW
ones that track initiation MATCHED to a catalogued object, relabelled, to the estimators, so:

* tracklets: the association node received every tracklet the source published on
  ``detections``, and its first decisions partition them — ``received = assigned + new +
  ambiguous + rejected (all reasons) + failed_tracklets + pending`` (``matched`` is a
  subset of ``new``); ``pending`` left at the end only while the node still waits for a
  catalogue (``waiting_for_catalogue``: none yet and its ``catalogue_wait`` not over; held,
  not lost);
* forwarding: every estimator received exactly the ``assigned + matched`` tracklets
  (``tracklets_received``), and the supervisor heard the same number on ``tracklets``;
* observations: every estimator received the source's single observations plus the
  observations inside the forwarded tracklets (counted by the supervisor on ``tracklets``);
  the rest of the source's observations are the held (new but not matched, ambiguous,
  pending) and rejected tracklets';
* decisions: the supervisor heard a first decision (ASSIGNED, NEW or AMBIGUOUS; only the
  first per ``(site_id, tracklet_id)`` counts) of every decided tracklet (``assigned + new +
  ambiguous``), so ``associations.csv`` is complete (later INITIATED, MATCHED or CLUTTER
  decisions replace a NEW one there).

Any failed equation is a loss (exit 3).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

#: Association-node decisions (diagnostics keys) that partition its received tracklets,
#: besides ``rejected_<reason>`` (all reasons summed).
DECISION_PARTS = ("assigned", "new", "ambiguous", "failed_tracklets", "pending")
#: Association.decision values of a tracklet's first decision (one per decided tracklet).
FIRST_DECISIONS = ("ASSIGNED", "NEW", "AMBIGUOUS")


def _integers(values: Mapping[str, str]) -> dict[str, int]:
    """Return the integer-valued diagnostics entries (others, e.g. ``last_batch_s``, dropped)."""
    out = {}
    for key, value in values.items():
        try:
            out[key] = int(value)
        except ValueError:
            continue
    return out


@dataclass
class AssociationAccount:
    """The association node's part of a run's count (module docstring)."""

    detections: int  #: tracklets the source published on ``detections``
    singles: int  #: observations the source published alone (on ``observations``)
    counts: dict[str, int]  #: the association node's integer diagnostics
    forwarded: int  #: relabelled tracklets the supervisor heard on ``tracklets``
    forwarded_observations: int  #: the observations inside them
    decisions_heard: int  #: tracklets whose first decision the supervisor heard
    tracklets_received: dict[str, int]  #: tracklets each estimator received, by name

    @classmethod
    def of(cls, detections: int, singles: int, association: Mapping[str, str],
           forwarded: Iterable[int], decisions: Iterable[Any],
           tracklets_received: dict[str, int]) -> AssociationAccount:
        """Build from the association node's diagnostics and what the supervisor heard.

        ``forwarded`` = (tracklets, observations) heard on ``tracklets``; ``decisions`` the
        ``Association`` messages heard (a tracklet's first decision counted once).
        """
        first = len({(msg.site_id, msg.tracklet_id) for msg in decisions
                     if msg.decision in FIRST_DECISIONS})  # fmt: skip
        return cls(detections, singles, _integers(association), *forwarded, first,
                   tracklets_received)

    @property
    def rejected(self) -> int:
        """Tracklets the association node rejected (every reason)."""
        return sum(n for key, n in self.counts.items() if key.startswith("rejected_"))

    def problems(self, received: Mapping[str, int]) -> list[str]:
        """Return the failed equations (module docstring); ``received``: by estimator."""
        c = self.counts
        decided = sum(c.get(k, 0) for k in DECISION_PARTS) + self.rejected
        found = []
        if c.get("received", 0) != self.detections:
            found.append(f"the association node received {c.get('received', 0)} of "
                         f"{self.detections} tracklets")
        if decided != c.get("received", 0):
            found.append(f"its decisions ({decided}) do not add up to the tracklets it "
                         f"received ({c.get('received', 0)})")
        if c.get("pending", 0) and not c.get("waiting_for_catalogue", 0):
            found.append(f"{c['pending']} tracklets still pending (not waiting for a "
                         "catalogue)")
        forwarded = c.get("assigned", 0) + c.get("matched", 0)
        if self.forwarded != forwarded:
            found.append(f"{self.forwarded} forwarded tracklets heard, {forwarded} assigned "
                         "or matched")
        found += [f"{name or '/estimator'} received {n} of {forwarded} forwarded tracklets"
                  for name, n in sorted(self.tracklets_received.items()) if n != forwarded]
        expected = self.singles + self.forwarded_observations
        found += [f"{name or '/estimator'} received {n} of {expected} observations"
                  for name, n in sorted(received.items()) if n != expected]
        first = sum(c.get(k, 0) for k in ("assigned", "new", "ambiguous"))
        if self.decisions_heard != first:
            found.append(f"{self.decisions_heard} of {first} decisions heard")
        return found

    def describe(self, published: int) -> str:
        """Return the association's counts, in tracklets and observations."""
        c = self.counts
        held = published - self.singles - self.forwarded_observations
        reasons = ", ".join(f"{key.removeprefix('rejected_')} {n}"
                            for key, n in sorted(c.items()) if key.startswith("rejected_") and n)
        return (f"association: {c.get('received', 0)} of {self.detections} tracklets "
                f"received, {c.get('assigned', 0)} assigned, {c.get('matched', 0)} matched "
                f"({self.forwarded_observations} observations forwarded), {c.get('new', 0)} "
                f"new, {c.get('ambiguous', 0)} ambiguous, {self.rejected} rejected"
                f"{f' ({reasons})' if reasons else ''}, "
                f"{c.get('failed_tracklets', 0)} failed, {c.get('pending', 0)} pending; "
                f"{held} observations held or rejected")


@dataclass
class Account:
    """End-to-end count of one run's observations (``Pipeline.account``)."""

    total: int  #: observations the source had to publish (the bag's, the scenario's)
    published: int  #: observations it published
    acknowledged: bool  #: every reader acknowledged every published message
    received: dict[str, int]  #: observations each estimator received, by name
    association: AssociationAccount | None = None  #: with the association node in the graph

    def problems(self) -> list[str]:
        """Why observations count as lost (empty: none lost)."""
        found = [] if self.acknowledged else ["the source's readers did not acknowledge "
                                              "everything"]
        if self.association is None:
            found += [f"{name or '/estimator'} received {n} of {self.total}"
                      for name, n in sorted(self.received.items()) if n != self.total]
        else:
            if self.published != self.total:
                found.append(f"the source published {self.published} of {self.total}")
            found += self.association.problems(self.received)
        return found

    @property
    def lost(self) -> bool:
        """True if anything was lost or does not add up (:meth:`problems`)."""
        return bool(self.problems())

    def describe(self) -> str:
        """One line (two with association): the counts, then "none lost" or what was lost."""
        received = ", ".join(f"{name or '/estimator'} {n}"
                             for name, n in sorted(self.received.items()))
        line = (f"observations: {self.total} to publish, {self.published} published, "
                f"received by {received}")
        if self.association is not None:
            line += "; " + self.association.describe(self.published)
        problems = self.problems()
        if not problems:
            return line + "; none lost"
        if self.association is not None:
            return line + "; LOST: " + "; ".join(problems)
        missing = max((self.total - n for n in self.received.values()), default=self.total)
        return line + (f"; LOST {missing}" if missing else "; MISMATCH") + (
            "" if self.acknowledged else " (the source's readers did not acknowledge "
                                         "everything)")
