# A detected maneuver (impulsive burn) of one catalogued object, between two of its nights,
# with the burn's estimate. Computed by geosync_estimator.core.maneuver_detection (the two
# tests) and geosync_estimator.core.maneuver_estimation (burn epoch and delta-v).
#
# Detection: two statistics against the previous converged (pre-burn) estimate, the prior:
#  - residual_chi2: the new night's angle residuals against the prior's prediction, weighted
#    by the prior's covariance mapped to the observations plus the measurement noise;
#    chi-square with residual_dof (2 per observation) degrees of freedom without a burn;
#  - element_chi2: the Mahalanobis distance between the hybrid elements of the prior and of
#    a fit of the new night(s) alone, both propagated to a common epoch, weighted by the sum
#    of both covariances (plus process noise); one statistic per element group, chi-square
#    with 2 dof each without a burn. element_group names the group that moved the most.
# Each statistic is gated at its false-alarm probability (Bonferroni share of the per
# object-night budget); detected = any gate exceeded.
#
# header.stamp    the detection time (the new night's last observation), UTC.
# header.frame_id "gcrf" (the frame of the states behind the estimate).
std_msgs/Header header

string object_id

# dimensionless, the residual chi-square, its degrees of freedom and its gate.
float64 residual_chi2
uint32 residual_dof
float64 residual_gate

# dimensionless, per element group chi-square (2 dof each) and the common gate, in the
# order EAST_WEST (mean-longitude drift and longitude at the common epoch; d a-bar, lambda),
# NORTH_SOUTH (Q1, Q2), ECCENTRICITY (ex, ey).
float64[3] element_chi2
float64 element_gate

string EAST_WEST = "EAST_WEST"
string NORTH_SOUTH = "NORTH_SOUTH"
string ECCENTRICITY = "ECCENTRICITY"
# The group with the largest element_chi2 / element_gate ratio, one of the constants above
# ("" when only the residual test fired and no post-burn fit was available).
string element_group

# dimensionless, the false-alarm probability per object-night the gates were set for.
float64 false_alarm_probability

# UTC: the last pre-burn observation and the first post-burn observation; the burn fell
# between them.
builtin_interfaces/Time last_pre_burn_stamp
builtin_interfaces/Time first_post_burn_stamp

# UTC, the estimated burn epoch (minimum of the position-mismatch statistic d2 over the gap);
# s, its 1-sigma uncertainty (half the width of the d2 <= d2_min + 1 interval); UTC, the 99 %
# window [burn_epoch_min, burn_epoch_max] where d2 <= d2_min + 6.63 (chi-square(1), 99 %).
builtin_interfaces/Time burn_epoch
float64 burn_epoch_sigma
builtin_interfaces/Time burn_epoch_min
builtin_interfaces/Time burn_epoch_max

# m/s, the impulsive delta-v in the pre-burn radial / in-track / cross-track frame at the burn
# epoch, and its 3x3 covariance (m^2/s^2), row-major.
float64[3] dv_ric
float64[9] dv_covariance

# UTC, the epochs of the pre-burn estimate (the prior) and of the post-burn estimate.
builtin_interfaces/Time pre_burn_epoch
builtin_interfaces/Time post_burn_epoch

# The estimate's revision: 0 when the burn is first detected (the post-burn estimate is the
# detecting night's own fit); each later refinement of the same burn (same object_id,
# last_pre_burn_stamp and first_post_burn_stamp, e.g. from the first converged post-burn
# window) is published again with revision + 1 and replaces the earlier ones.
uint32 revision
