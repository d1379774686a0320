# One optical angles-only observation of a resident space object, taken from a ground site:
# either topocentric azimuth/elevation (angle_type ANGLE_AZEL) or topocentric right
# ascension/declination (angle_type ANGLE_RADEC). The fields of the other type are 0.
#
# header.stamp    observation epoch, UTC (POSIX seconds + nanoseconds): the time the light
#                 was received at the sensor.
# header.frame_id AZEL: the site's ENU frame, "<site_id>_enu" (see README "Frames").
#                 RADEC: the RA/Dec frame, "gcrf" or "eme2000".
std_msgs/Header header

# Catalogue identifier of the observed object (e.g. "TDRS-8" or a NORAD number); "" = not
# identified (a survey sensor's detection: data association decides; the estimator counts
# such observations as "unidentified" and keeps them out of the fits).
string object_id
# Identifier of the observing site; must match a published SensorSite.site_id.
string site_id

# Which angle pair the observation carries. 0 = AZEL (the value every bag recorded before
# this field existed holds), 1 = RADEC.
uint8 ANGLE_AZEL = 0
uint8 ANGLE_RADEC = 1
uint8 angle_type

# How the angles were reduced (geosync_propagator.core.reductions.REDUCTIONS):
# "geometric" (light-time corrected direction, no aberration), "astrometric" (star-referenced:
# what a plate solved against a star catalogue gives), "apparent" (aberration of the observer's
# motion applied once: what a mount's az/el sees). "" = the type's default: "geometric" for
# AZEL, "astrometric" for RADEC.
string reduction

# AZEL only (0 for RADEC). Topocentric, in the site's East-North-Up frame (ENU, WGS84
# ellipsoid normal).
# rad, in [0, 2*pi): measured from north toward east (clockwise seen from above).
# This is the astronomical/Orekit convention, NOT REP-103 yaw (which is from east, CCW).
float64 azimuth
# rad, in [-pi/2, pi/2]: angle above the local horizontal plane (ENU east-north plane).
float64 elevation

# AZEL only (0 for RADEC).
# rad, 1-sigma uncertainty of azimuth (of the angle itself, not of the on-sky arc
# azimuth * cos(elevation)); > 0.
float64 sigma_azimuth
# rad, 1-sigma uncertainty of elevation; > 0.
float64 sigma_elevation

# RADEC only (0 for AZEL). Topocentric, in the frame named by header.frame_id.
# rad, in [0, 2*pi): right ascension.
float64 right_ascension
# rad, in [-pi/2, pi/2]: declination.
float64 declination
# rad, 1-sigma uncertainty of right ascension (of the angle itself, not of the on-sky arc
# right_ascension * cos(declination)); > 0.
float64 sigma_right_ascension
# rad, 1-sigma uncertainty of declination; > 0.
float64 sigma_declination
