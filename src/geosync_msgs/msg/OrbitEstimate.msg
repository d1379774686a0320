# Result of one batch least-squares orbit fit of one object over a window of observations.
# A fit that did not converge is published with converged = false and status != STATUS_OK;
# its states are the last iterate and must not be used as an orbit.
#
# header.stamp    estimation epoch, UTC (the epoch of both state representations).
# header.frame_id "gcrf".
std_msgs/Header header

uint8 STATUS_OK = 0              # converged
uint8 STATUS_MAX_ITERATIONS = 1  # iteration limit reached before convergence
uint8 STATUS_DIVERGED = 2        # residual RMS grew / state correction exploded
uint8 STATUS_SINGULAR = 3        # normal matrix singular or ill-conditioned (unobservable)
uint8 STATUS_INSUFFICIENT_DATA = 4  # too few usable observations, or no geometry
uint8 STATUS_INTERNAL_ERROR = 5  # the estimator failed (exception class and text in message)
uint8 STATUS_BAD_COVARIANCE = 6  # converged, but the covariance is not symmetric positive definite

string object_id
# "hybrid" or "cartesian": the state space in which the fit was solved.
string method

# The estimate at header.stamp in both representations.
HybridElements hybrid
CartesianState cartesian

# Covariance of [lambda, delta_a, ex, ey, q1, q2], row-major 6x6.
# Units: rad^2 for lambda-lambda, dimensionless products otherwise (rad x 1 off-diagonal).
float64[36] covariance_hybrid
# Covariance of [x, y, z, vx, vy, vz] in GCRF, row-major 6x6.
# Units: m^2 (position block), m^2/s (cross block), m^2/s^2 (velocity block).
float64[36] covariance_cartesian

uint32 observations_used
# Observations edited out (k-sigma outliers or rejected as invalid) in this window.
uint32 observations_rejected
uint32 iterations
bool converged
uint8 status
# rad, weighted-residual root mean square of the accepted observations (angles).
float64 residual_rms
# dimensionless, 2-norm condition number of the final normal matrix.
float64 condition_number

# UTC, first and last observation epoch of the window that was fitted.
builtin_interfaces/Time window_start
builtin_interfaces/Time window_end

# How the fit was started: "previous estimate" (propagated across the gap, with its
# covariance as a priori when apriori_weighted) or "circular GEO IOD".
string initial_guess
bool apriori_weighted
# s, from the epoch of the previous converged estimate of this object to the first
# observation of this window after it (the silence bridged); NaN when there is none.
float64 gap_since_previous

# Human-readable status, e.g. "converged in 4 iterations" or the reason of a failure.
string message

# Solar radiation pressure coefficient times area-to-mass ratio used by the fit, m^2/kg:
# the fitted value with the estimator's solve_cr (its 1-sigma in srp_cr_area_to_mass_sigma),
# else the C_r of the fit's force model (the configured cr, or the C_r the object's previous
# estimate solved) times area / mass (sigma 0). Predictions from this estimate should use it.
float64 srp_cr_area_to_mass
float64 srp_cr_area_to_mass_sigma

# Characterisation of the object from its history of converged estimates and detected burns
# (geosync_estimator.core.characterisation): "ACTIVE" (stationkept), "DRIFTING" or
# "LIBRATING" (inactive); "" when not characterised (e.g. this fit did not converge).
string characterisation
# Which rule decided, e.g. "2 burn(s) detected".
string characterisation_reason
# Converged estimates in the history behind it, and burns detected on the object.
uint32 characterisation_estimates
uint32 maneuvers_detected
# rad/s, the mean-longitude drift rate of the history and its 1-sigma.
float64 drift_rate
float64 drift_rate_sigma
