# Hybrid supervisor state xi = (x_hat, q, p, tau) after evaluating the jumps of one
# sample (SPEC section 4). Controller nodes run the law named in active_law.

# Logic mode q and the law it applies.
int8 Q_CATCH_UPRIGHT=-3  # kappa_u: catch at the upright A_u
int8 Q_CATCH_REST=-2     # kappa_r: catch at rest A_r
int8 Q_RECOVERY=0        # kappa_e: remove energy
int8 Q_THROW_DOWN=1      # alpha_ur_r (p = 1) or alpha_ru_r (p = 2)
int8 Q_THROW_UP=2        # alpha_r_u
int8 Q_RESET=4           # kappa_0: reset / calibration

# Path p (which throw down applies in q = 1).
uint8 P_FROM_UR=1        # throw down from A_ur
uint8 P_FROM_RU=2        # throw down from A_ru

# stamp: time of the sample (copied from the StateEstimate used).
std_msgs/Header header

# Control-loop sample index k.
uint64 sample

# Estimate the jumps were evaluated on: [phi1 (rad), dphi1 (rad/s), phi2 (rad), dphi2 (rad/s)].
float64[4] x_hat

# Logic mode (Q_* above) and path (P_* above).
int8 q
uint8 p

# Timer tau: time spent in the current mode (s), 0 at the sample of a jump.
float64 tau

# Samples spent in the current mode (tau = steps_in_mode * Ts), 0 at the sample of a jump.
uint64 steps_in_mode

# Law applied at this sample: "kappa_u", "kappa_r", "kappa_e", "alpha_ur_r",
# "alpha_ru_r", "alpha_r_u" or "kappa_0".
string active_law

# True if the law (re)started at this sample (its internal state, e.g. a throw's clock,
# starts from zero).
bool law_entered

# Energies W = K + U of x_hat (J, SPEC section 2), each zero at its equilibrium:
# A_u (both links up), A_r (rest), A_ur (link 1 up, link 2 down), A_ru (link 1 down, link 2 up).
float64 w_u
float64 w_r
float64 w_ur
float64 w_ru

# The most recent jump (of q, or of p by rule 11). last_jump_rule = 0: no jump yet
# (then the other last_jump_* fields are 0).
# Time of the sample at which it happened (s, same time base as header.stamp).
float64 last_jump_time
# Mode before and after the jump (Q_* above; equal for a path jump).
int8 last_jump_from
int8 last_jump_to
# Rule that fired (1..11, numbering of SPEC section 4).
uint8 last_jump_rule
# True if a jump happened at this sample.
bool jumped

# Cumulative calibration offsets subtracted from the encoder angles [phi1, phi2] (rad).
float64[2] angle_offsets
# True if the offsets were re-zeroed at this sample (rule 9, end of calibration).
bool rezeroed
