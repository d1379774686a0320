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
* the match of an object initiated here: INITIATED with that id (counted
  ``initiation_joined_tracklets``; no new estimate);
* the match of an estimator's object (``initiation_matched_catalogue`` groups: a
  mispredicted one): one MATCHED ``Association`` per tracklet (object_id = the object, dof
  6, gate the match's chi-square gate; statistic NaN until ``core.track_initiation`` passes
  the match's d^2 on) and the tracklet itself, relabelled with the object's id, to be
  forwarded on ``tracklets`` (the estimator gets the data of the object it mispredicted);
  counted ``matched``.

A NEW tracklet not linked ``initiation_horizon`` s (data time) after it gets CLUTTER.
Counters (the node's ``/diagnostics``): ``pool`` (size), ``matched``,
``initiation_joined_tracklets``, ``initiation_failures`` (a step that raised), and the
pool's ``initiation_linked``, ``_initiated``, ``_clutter``, ``_iod_failures``,
``_fit_rejected``, ``_iod_circular`` / ``_iod_admissible_region`` (which IOD started each
promoted fit), ``_matched_catalogue`` (groups) and ``_dropped`` (pool over capacity: the
oldest judged CLUTTER early). Units: SI; epochs UTC.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node
from scipy.stats import chi2

from geosync_estimator.association_messages import later_decision, relabelled
from geosync_estimator.core.association import AssociationConfig
from geosync_estimator.core.initiation_matching import STATE_DOF
from geosync_estimator.core.track_initiation import Initiated, InitiationConfig, TrackletPool
from geosync_estimator.estimate_messages import estimate_message
from geosync_msgs.msg import Association, OrbitEstimate, Tracklet
from geosync_propagator.conversions import epoch_from_stamp
from geosync_propagator.core.catalogue_prediction import CatalogueConfig
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.ros_common import declare_checked, describe_exception
from geosync_sim_sensor.core.records import TrackletRecord

Key = tuple[str, str]  # (site_id, tracklet_id)


def declare_initiation(node: Node, catalogue: CatalogueConfig,
                       sigma_v: np.ndarray) -> InitiationConfig:  # fmt: skip
    """Declare the track initiation parameters on ``node``; return their configuration.

    ``catalogue`` gives the dynamics (forces, mass, area, C_r), ``sigma_v`` (m/s, RIC) the
    burn hypothesis of the catalogue match.
    """
    return InitiationConfig(
        horizon_s=declare_checked(node, "initiation_horizon", 2.0 * 86_400.0,
                                  "s of data time after which an unlinked NEW tracklet "
                                  "is CLUTTER", (3600.0, 30.0 * 86_400.0)),
        chain_gap_s=declare_checked(node, "chain_gap", 3600.0, "s, largest gap between "
                                    "chained tracklets of one site", (60.0, 86_400.0)),
        max_drift=math.radians(declare_checked(
            node, "max_drift", 3.0, "deg/day, largest longitude drift of the pair "
            "pre-gate", (0.0, 360.0))) / 86_400.0,
        min_tracklets=declare_checked(node, "min_tracklets", 3, "tracklets of a "
                                      "promoted object", (3, 1000)),
        gate_probability=declare_checked(node, "initiation_gate_probability", 0.999,
                                         "chi-square quantile of the confirming fit "
                                         "(2N - 6 dof)", (1e-6, 1.0 - 1e-12)),
        max_position_sigma=declare_checked(node, "max_position_sigma", 10e3, "m, largest "
                                           "position sigma of a promoted fit", (1.0, 1e8)),
        capacity=declare_checked(node, "pool_capacity", 10_000, "NEW tracklets kept for "
                                 "linking (beyond: the oldest are CLUTTER)", (1, 10**7)),
        forces=catalogue.forces, mass=catalogue.mass, area=catalogue.area,
        cr=catalogue.cr, match_sigma_v=tuple(sigma_v.tolist()),
    )  # fmt: skip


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
        ``matched`` (tracklets forwarded as MATCHED), ``initiation_joined_tracklets``,
        ``initiation_failures`` and the pool's own counters as ``initiation_<key>``.

    """

    def __init__(self, config: InitiationConfig, logger: RcutilsLogger) -> None:
        self.config = config
        self.pool = TrackletPool(config)
        self._logger = logger
        self._pooled: dict[Key, tuple[Association, Tracklet]] = {}  # first decision, tracklet
        self._initiated_ids: set[str] = set()  # objects initiated here
        self.counts: dict[str, int] = {"matched": 0, "initiation_joined_tracklets": 0,
                                       "initiation_failures": 0}  # fmt: skip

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
            if not new.matched:
                self._promote(new, out)
            elif new.object_id in self._initiated_ids:
                self._join(new, out)
            else:
                self._forward(new, out)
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
        self._initiated(new, list(new.tracklets), out)
        self._logger.info(f"new object {new.object_id} from {len(new.tracklets)} "
                          f"tracklets, chi2/dof {new.chi2_per_dof:.3f}")
        self._initiated_ids.add(new.object_id)

    def _join(self, new: Initiated, out: Outcome) -> None:
        """Join a group that matched an object initiated here: INITIATED with its id."""
        keys = [key for key in new.tracklets if key in self._pooled]
        self._initiated(new, keys, out)
        self.counts["initiation_joined_tracklets"] += len(keys)
        self._logger.info(f"{len(keys)} NEW tracklets joined initiated object "
                          f"{new.object_id}")  # fmt: skip

    def _forward(self, new: Initiated, out: Outcome) -> None:
        """Forward a group that matched an estimator's object: MATCHED, relabelled."""
        keys = [key for key in new.tracklets if key in self._pooled]
        gate = float(chi2.ppf(self.config.gate_probability, STATE_DOF))
        for key in keys:
            first, msg = self._pooled.pop(key)
            out.decisions.append(later_decision(first, Association.MATCHED, new.object_id,
                                                math.nan, STATE_DOF, gate))  # fmt: skip
            out.forwarded.append(relabelled(msg, new.object_id))
        self.counts["matched"] += len(keys)
        self._logger.info(f"{len(keys)} NEW tracklets are catalogued object "
                          f"{new.object_id}: MATCHED, forwarded")  # fmt: skip

    def _initiated(self, new: Initiated, keys: list[Key], out: Outcome) -> None:
        """Decide the pooled tracklets ``keys`` of ``new`` INITIATED (statistic chi2/dof)."""
        dof = 2 * new.fit.observations_used - 6
        gate = float(chi2.ppf(self.config.gate_probability, dof)) / dof  # on chi2 / dof
        for key in keys:
            first, _ = self._pooled.pop(key)
            out.decisions.append(later_decision(first, Association.INITIATED, new.object_id,
                                                new.chi2_per_dof, dof, gate))  # fmt: skip
