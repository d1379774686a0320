# One optical angles-only (azimuth/elevation) observation of a resident space object,
# taken from a ground site. Angles are topocentric, in the site's East-North-Up frame
# (ENU, WGS84 ellipsoid normal), as observed (light-time included, no aberration removed).
#
# header.stamp    observation epoch, UTC (POSIX seconds + nanoseconds): the time the light
#                 was received at the sensor.
# header.frame_id the site's ENU frame, "<site_id>_enu" (see README "Frames").
std_msgs/Header header

# Catalogue identifier of the observed object (e.g. "TDRS-8" or a NORAD number); non-empty.
string object_id
# Identifier of the observing site; must match a published SensorSite.site_id.
string site_id

# rad, in [0, 2*pi): measured from north toward east (clockwise seen from above).
# This is the astronomical/Orekit convention, NOT REP-103 yaw (which is from east, CCW).
float64 azimuth
# rad, in [-pi/2, pi/2]: angle above the local horizontal plane (ENU east-north plane).
float64 elevation

# rad, 1-sigma uncertainty of azimuth (of the angle itself, not of the on-sky arc
# azimuth * cos(elevation)); > 0.
float64 sigma_azimuth
# rad, 1-sigma uncertainty of elevation; > 0.
float64 sigma_elevation
