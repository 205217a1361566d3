# The plant's answer to a DisturbanceRequest.

# stamp: time the answer was sent.
std_msgs/Header header

# Id of the DisturbanceRequest answered.
uint32 id

# True if the disturbance was (or is being) applied; false if it was rejected.
bool applied

# Simulation time (s) at which it took effect; NaN if not applied.
float64 applied_at

# Why it was rejected (empty if applied).
string reason
