# The paper's hybrid element set X = [lambda, delta_a, ex, ey, q1, q2] (eq. 7c), an
# osculating, non-singular description of a near-geosynchronous orbit, referred to GCRF.
#
# header.stamp    element epoch t, UTC.
# header.frame_id "gcrf" (the inertial frame the elements are referred to).
std_msgs/Header header

# rad, lambda = (omega + Omega + nu) - G(t) (eq. 1a): the spacecraft sidereal angle
# s = omega + Omega + nu (true longitude) minus the Greenwich angle G(t); in [0, 2*pi).
float64 longitude
# dimensionless, delta_a = (a - A) / A with A = 42,164.2 km (eq. 1b).
float64 delta_a
# dimensionless, ex = e cos(omega + Omega) (eq. 1c).
float64 ex
# dimensionless, ey = e sin(omega + Omega) (eq. 1d).
float64 ey
# dimensionless, q1 = tan(i/2) sin(Omega) (eq. 7a).
float64 q1
# dimensionless, q2 = tan(i/2) cos(Omega) (eq. 7b).
float64 q2

# rad, the Greenwich angle G(t) at header.stamp used to form longitude; G(t) = G0 +
# omega_E (t - t0) with G0 the GMST (IAU 2006) at the reference epoch (eq. 1h).
float64 greenwich_angle
# m^3/s^2, gravitational parameter used to relate delta_a, position and velocity.
float64 gm
