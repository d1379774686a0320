# A ground observing site, by its geodetic coordinates on the WGS84 ellipsoid.
# Published latched (transient-local) so that late joiners learn every site.
#
# header.stamp    time the site description was issued, UTC (informational).
# header.frame_id "earth" (ITRF, REP-105).
std_msgs/Header header

# Unique site identifier, referenced by AngularObservation.site_id; non-empty.
string site_id

# rad, geodetic latitude (WGS84), in [-pi/2, pi/2], positive north.
float64 latitude
# rad, geodetic longitude (WGS84), in (-pi, pi], positive east.
float64 longitude
# m, height above the WGS84 ellipsoid.
float64 height

# rad, lowest elevation at which the site observes (horizon/elevation mask), informational.
float64 elevation_mask
