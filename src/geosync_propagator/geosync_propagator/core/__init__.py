"""Pure numeric astrodynamics core of geosync.

Nothing under ``geosync_propagator.core`` imports rclpy or any ``*_msgs`` package; it
depends on numpy, scipy, pyerfa, jplephem/de421 and astropy-iers-data only.

Conventions used throughout the core:

* SI units: metres, metres per second, radians, seconds.
* Vectors are ``(3,)`` arrays, states ``(6,)`` arrays ``[x, y, z, vx, vy, vz]``;
  stacks of them are ``(N, 3)`` / ``(N, 6)``.
* Inertial vectors are in GCRF unless a name says otherwise (``*_itrf``, ``*_enu``).
"""
