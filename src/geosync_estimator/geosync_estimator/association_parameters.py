"""The association node's association and track initiation parameters, declared.

Each parameter is declared with its unit, default and range (``ros_common.declare_checked``:
a bad value refuses to start the node); ``config/association.yaml`` documents them all.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from rclpy.node import Node

from geosync_estimator.core.association import CATALOGUE_DYNAMICS, AssociationConfig
from geosync_estimator.core.track_initiation import InitiationConfig
from geosync_propagator.core.catalogue_prediction import CatalogueConfig
from geosync_propagator.ros_common import declare_checked


def declare_association(node: Node) -> AssociationConfig:
    """Declare the association parameters on ``node``; return their configuration."""
    return AssociationConfig(
        gate_probability=declare_checked(node, "gate_probability", 0.999,
                                         "chi-square gate quantile on d2 (4 dof)",
                                         (1e-6, 1.0 - 1e-12)),
        ambiguity_margin=declare_checked(node, "ambiguity_margin", 2.0 * math.log(100.0),
                                         "d2 margin below which an alternative "
                                         "assignment makes a decision AMBIGUOUS",
                                         (0.0, 1e6)),
        step=declare_checked(node, "prediction_step", 600.0,
                             "s, catalogue prediction grid step", (1.0, 3600.0)),
        catalogue=replace(
            CATALOGUE_DYNAMICS,
            forces=declare_checked(node, "forces", CatalogueConfig.forces,
                                   "catalogue prediction force model"),
            step=declare_checked(node, "propagation_step", CATALOGUE_DYNAMICS.step,
                                 "s, RK8 step of the shared catalogue propagation",
                                 (1.0, 3600.0))),
    )  # fmt: skip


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
