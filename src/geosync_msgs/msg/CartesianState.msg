# Inertial (or Earth-fixed) position and velocity of a spacecraft.
#
# header.stamp    epoch of the state, UTC.
# header.frame_id the frame: "gcrf" (inertial, default), "eme2000", or "earth" (ITRF).
std_msgs/Header header

# m, position of the spacecraft's centre of mass from the Earth's centre, in frame_id.
geometry_msgs/Point position
# m/s, velocity relative to frame_id.
geometry_msgs/Vector3 velocity
