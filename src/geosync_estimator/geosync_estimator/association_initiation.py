"""The association node's track initiation side: NEW tracklets -> new or matched objects.

``association_node`` hands every NEW tracklet of a batch to an :class:`Initiation`, which
pools it (``core.track_initiation.TrackletPool``, bounded by ``pool_capacity``), links and
confirms groups after each batch, and returns what the node must publish
(:class:`Outcome`); it publishes nothing itself, so that all publication stays on the node's
paced writers. Each confirmed group is first tested against the node's catalogue (the
estimators' objects and those initiated here; ``core.initiation_matching``: the fit's 6-D
state against each orbit propagated to the fit's epoch, profiled over C_r A/m up to 30
m^2/kg and widened by the ``maneuver_sigma_v`` burn). Then:

* no match, a new object ``NEW-<site>-<tracklet id>``: one INITIATED ``Association`` per
  tracklet (a second message for it; statistic = the confirming fit's chi-square per
  degree of freedom, dof = 2 N - 6, gate = its chi-square gate / dof) and the fit as a
  converged ``OrbitEstimate`` (``initial_guess`` "track initiation", both state
  representations and covariances) for ``orbit_estimates`` (latched: the estimator takes it
  as the object's prior, the propagator serves it), catalogued by the node at once so that
  the object's later tracklets are ASSIGNED. The INITIATED tracklets are NOT forwarded:
  their information is in the estimate, which the estimator uses as a priori; fitting them
  again with it would count them twice (and in fixed windows the older periods would be
  refused as ``before_retained_history``);
* a match of a catalogued object (``initiation_matched_catalogue`` groups: one the
  estimators track, or one initiated here in an earlier step, which they track from its
  initiation estimate on; groups of one step matching each other are merged by the pool):
  the object was mispredicted (e.g. a high area-to-mass one, or after a burn the
  re-acquisition missed). One MATCHED ``Association`` per tracklet (object_id = the object,
  statistic the match test's d^2, dof 6, gate its chi-square gate) and the tracklet itself,
  relabelled with the object's id, to be forwarded on ``tracklets``: the estimator gets the
  data of the object it mispredicted and refits it (with ``solve_cr`` its C_r A/m too), so
  its later tracklets are ASSIGNED; counted ``matched``. INITIATED thus marks only a promotion.

A NEW tracklet not linked ``initiation_horizon`` s (data time) after it gets CLUTTER.
Counters (the node's ``/diagnostics``): ``pool`` (size), ``matched``,
``initiation_failures`` (a step that raised), and the
pool's ``initiation_linked``, ``_initiated``, ``_clutter``, ``_iod_failures``,
``_fit_rejected``, ``_iod_circular`` / ``_iod_admissible_region`` (which IOD started each
promoted fit), ``_matched_catalogue`` (groups), ``_merged`` and ``_dropped`` (pool over
capacity: the oldest judged CLUTTER early). Units: SI; epochs UTC.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
from rclpy.impl.rcutils_logger import RcutilsLogger
from scipy.stats import chi2

from geosync_estimator.association_messages import later_decision, relabelled
from geosync_estimator.core.association import AssociationConfig
from geosync_estimator.core.initiation_matching import STATE_DOF
from geosync_estimator.core.track_initiation import Initiated, InitiationConfig, TrackletPool
from geosync_estimator.estimate_messages import estimate_message
from geosync_msgs.msg import Association, OrbitEstimate, Tracklet
from geosync_propagator.conversions import epoch_from_stamp
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.ros_common import describe_exception
from geosync_sim_sensor.core.records import TrackletRecord

Key = tuple[str, str]  # (site_id, tracklet_id)


@dataclass
class Outcome:
    """What one initiation step asks the node to publish, in this order."""

    estimates: list[OrbitEstimate] = field(default_factory=list)  #: new objects' fits
    catalogued: dict[str, OrbitState] = field(default_factory=dict)  #: to catalogue at once
    decisions: list[Association] = field(default_factory=list)  #: second decisions
    forwarded: list[Tracklet] = field(default_factory=list)  #: MATCHED, relabelled


class Initiation:
    """The pool of NEW tracklets and the decisions taken on them (module docstring).

    Attributes
    ----------
    counts : dict
        ``matched`` (tracklets forwarded as MATCHED), ``initiation_failures`` and the
        pool's own counters as ``initiation_<key>``.

    """

    def __init__(self, config: InitiationConfig, logger: RcutilsLogger) -> None:
        self.config = config
        self.pool = TrackletPool(config)
        self._logger = logger
        self._pooled: dict[Key, tuple[Association, Tracklet]] = {}  # first decision, tracklet
        self.counts: dict[str, int] = {"matched": 0, "initiation_failures": 0}

    def __len__(self) -> int:
        return len(self.pool)

    def step(self, fresh: list[tuple[TrackletRecord, Tracklet, Association]],
             sites: dict[str, Site], association: AssociationConfig,
             catalogue: dict[str, OrbitState]) -> Outcome:  # fmt: skip
        """Pool ``fresh`` (record, tracklet, its NEW decision), link, promote, judge clutter.

        ``catalogue``: the node's catalogue now (what a confirmed group is matched against).
        A step that raises ``ValueError`` (e.g. an epoch outside the EOP table) is counted
        ``initiation_failures`` and logged; the expired tracklets are still judged.
        """
        out = Outcome()
        for record, msg, decision in fresh:
            self._pooled[(record.site_id, record.tracklet_id)] = (decision, msg)
        try:
            clutter = self.pool.add([record for record, _, _ in fresh], sites)
            promoted = self.pool.initiate(sites, association, catalogue)
        except ValueError as error:
            self.counts["initiation_failures"] += 1
            self._logger.error(f"track initiation failed (counted initiation_failures): "
                               f"{describe_exception(error)}")  # fmt: skip
            clutter, promoted = [], []
        clutter += self.pool.expire()
        for key, value in self.pool.counts.items():
            self.counts[f"initiation_{key}"] = value
        for new in promoted:
            (self._forward if new.matched else self._promote)(new, out)
        for key in clutter:
            first = self._pooled.pop(key, None)
            if first is not None:
                out.decisions.append(later_decision(first[0], Association.CLUTTER, "",
                                                    math.nan, 0, math.nan))  # fmt: skip
        return out

    def _promote(self, new: Initiated, out: Outcome) -> None:
        """Publish a new object: its estimate and catalogue entry, INITIATED decisions."""
        fit, config = new.fit, self.config
        force = SimpleNamespace(eop_policy="raise", mu=self.pool.mu, area=config.area,
                                mass=config.mass)  # what the message building reads
        start = min((epoch_from_stamp(self._pooled[key][0].tracklet_stamp)
                     for key in new.tracklets), key=lambda e: e - fit.epoch)  # fmt: skip
        estimate = estimate_message(new.object_id, start, fit.epoch, fit, force, config.cr,
                                    config.area, config.mass)  # fmt: skip
        estimate.status, estimate.converged = OrbitEstimate.STATUS_OK, True
        estimate.initial_guess = "track initiation"
        estimate.message = (f"initiated from {len(new.tracklets)} tracklets, chi2/dof "
                            f"{new.chi2_per_dof:.3f}")
        out.estimates.append(estimate)
        out.catalogued[new.object_id] = OrbitState(
            fit.epoch, np.asarray(fit.cartesian, float),
            np.asarray(fit.covariance_cartesian, float))
        dof = 2 * new.fit.observations_used - 6
        gate = float(chi2.ppf(self.config.gate_probability, dof)) / dof  # on chi2 / dof
        for key in new.tracklets:
            first, _ = self._pooled.pop(key)
            out.decisions.append(later_decision(first, Association.INITIATED, new.object_id,
                                                new.chi2_per_dof, dof, gate))  # fmt: skip
        self._logger.info(f"new object {new.object_id} from {len(new.tracklets)} "
                          f"tracklets, chi2/dof {new.chi2_per_dof:.3f}")

    def _forward(self, new: Initiated, out: Outcome) -> None:
        """Forward a group that matched a catalogued object: MATCHED, relabelled."""
        keys = [key for key in new.tracklets if key in self._pooled]
        match = new.match
        for key in keys:
            first, msg = self._pooled.pop(key)
            out.decisions.append(later_decision(first, Association.MATCHED, new.object_id,
                                                match.statistic, STATE_DOF, match.gate))
            out.forwarded.append(relabelled(msg, new.object_id))
        self.counts["matched"] += len(keys)
        self._logger.info(f"{len(keys)} NEW tracklets are catalogued object "
                          f"{new.object_id}: MATCHED, forwarded")  # fmt: skip
