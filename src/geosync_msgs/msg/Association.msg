# The data-association decision for one unidentified tracklet: which catalogued object it is
# (ASSIGNED), that it matches no catalogued object and is kept for initiation (NEW), or that
# two or more catalogued objects explain it about equally well (AMBIGUOUS). Published by the
# association_node for every tracklet it accepted (a rejected tracklet is counted in
# /diagnostics instead).
#
# The statistic is the squared Mahalanobis distance between the tracklet's attributable
# (angles and angle rates at its mid time, fitted to its observations) and the candidate's
# predicted attributable: d2 = r^T (C_tracklet + C_predicted)^-1 r, r = (angle_1, angle_2,
# rate_1, rate_2) residual (angle_1 wrapped to (-pi, pi]), chi-square with `dof` degrees of
# freedom under the hypothesis that the tracklet is that object.
#
# header.stamp    the attributable's epoch, UTC: the mid time of the tracklet's observations.
# header.frame_id the tracklet's angle frame ("<site_id>_enu" for AZEL, "gcrf"/"eme2000" for
#                 RADEC), as Tracklet.header.frame_id.
std_msgs/Header header

# Tracklet.tracklet_id and Tracklet.site_id of the tracklet decided on.
string tracklet_id
string site_id
# UTC, Tracklet.header.stamp (its first observation's stamp).
builtin_interfaces/Time tracklet_stamp

string ASSIGNED = "ASSIGNED"
string NEW = "NEW"
string AMBIGUOUS = "AMBIGUOUS"
# Later decisions on a NEW tracklet (a second Association message for the same tracklet):
# INITIATED: linked with other NEW tracklets into a new catalogue object, confirmed by a fit
# (object_id = the new object's id, statistic = that fit's residual chi-square per degree
# of freedom); CLUTTER: never linked within the linking horizon: judged a false detection.
# MATCHED: linked with other NEW tracklets into a group that a confirming fit found to be an
# already catalogued object (one the estimator tracks), so no new object: the tracklet is
# forwarded (republished on `tracklets` with object_id = that object; statistic = the
# group's match statistic, the squared Mahalanobis distance of the match test).
string INITIATED = "INITIATED"
string CLUTTER = "CLUTTER"
string MATCHED = "MATCHED"
# One of the constants above.
string decision

# ASSIGNED: the catalogue object the tracklet was assigned to (it is republished on
# `tracklets` with this object_id). AMBIGUOUS: the object the night's assignment chose,
# informative only (the tracklet is not republished). NEW: "".
string object_id

# dimensionless, d2 of object_id (NaN for NEW when no candidate passed the pre-gate; for NEW
# otherwise the smallest d2 found, which exceeds the gate or lost the assignment).
float64 statistic
# Degrees of freedom of the chi-square distribution of d2 (4: two angles, two rates).
uint32 dof
# dimensionless, the chi-square gate on d2 (e.g. 18.47 = 99.9 % for 4 dof).
float64 gate

# The candidate with the next-smallest d2 ("" and NaN when there is none).
string runner_up_id
float64 runner_up_statistic

# Catalogue objects that passed the angular pre-gate and had d2 evaluated.
uint32 candidates

# True when the tracklet was ASSIGNED only by the re-acquisition pass: against catalogued
# objects that no tracklet of the batch matched, with the predicted covariance widened by a
# maneuver hypothesis (an impulsive delta-v since the estimate's epoch); statistic and gate
# are then those of the widened covariance. The estimator tests such a night for a burn.
bool maneuver_hypothesis
