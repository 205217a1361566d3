# Estimated Pendubot state at one control sample (published by the observer node).
#
# State convention (SPEC section 1): phi1 = link-1 (actuated shoulder) angle from the upward
# vertical, phi2 = link-2 angle relative to link 1; angles in rad, not wrapped.

# stamp: time of the measurement sample this estimate belongs to (sim time in lockstep
# mode, wall clock in real-time mode). frame_id: unused (empty).
std_msgs/Header header

# Control-loop sample index k of the measurement (0 at the start of the run).
uint64 sample

# Observer that produced the estimate (e.g. "fd", "hgo", "smo", "luenberger", "ekf", "mhe").
string observer

# Estimated state x_hat = [phi1 (rad), dphi1 (rad/s), phi2 (rad), dphi2 (rad/s)].
float64[4] x_hat
