# One jump of the hybrid supervisor (SPEC section 4): its explanation of itself.
# Published once per jump on supervisor/jumps (reliable, transient local: late joiners get the
# recent history).

# stamp: time of the sample at which the jump happened.
std_msgs/Header header

# Control-loop sample index k of the jump.
uint64 sample

# Logic mode q before and after (SupervisorStatus.Q_*; equal for a path-only jump, rule 11).
int8 from_q
int8 to_q

# Path p before and after (SupervisorStatus.P_*).
uint8 from_p
uint8 to_p

# Rule that fired (1..11, numbering of SPEC section 4).
uint8 rule

# Human-readable reason, e.g. "W_u < c_u: catch at upright".
string reason
