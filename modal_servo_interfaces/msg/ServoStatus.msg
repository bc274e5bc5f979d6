# One tick of modal_servo's servo_node (the typed twin of ~/status, which is JSON).

std_msgs/Header header

# idle, running, converged or stalled
string mode
# the law's phase: paper (one step per tick), or probe, step, polish, done (local_jacobian)
string phase
# why the commands are zero: a Hold name (NONE when moving, GATED, TRAVEL, STALE_CLOUD, ...)
string hold
# the full text of the hold, e.g. "travel limit: a manipulation point is 0.101 m from ..."
string hold_detail
bool has_goal
uint64 tick

# ||e_s||: the feature error (modal features, m; region means and residuals, m; turns, rad)
float64 feature_error
# rho: the filtered error in units of the features' noise (1: at the noise floor)
float64 noise_ratio

# per manipulator, in `manipulators` order (one entry for the default unnamed arm)
string[] manipulators
# the twist each arm was sent, base frame
geometry_msgs/Twist[] command
# m, each arm's manipulation point from where the servo started (safety.max_travel)
float64[] travel
# rad, each arm's turn from where the servo started (safety.max_turn)
float64[] turn
