# Shoulder torque command from a controller node to the plant / driver.

# stamp: stamp of the sample this command answers (copied from the SupervisorStatus),
# so receivers can measure the loop latency.
std_msgs/Header header

# Control-loop sample index k this command answers (lockstep mode matches on it).
uint64 sample

# Torque at the actuated joint 1 (N*m), before the driver's saturation.
# NaN means "no command" (the sender is not the active controller at this sample);
# the driver treats any other non-finite value as an error.
float64 torque

# Node name of the controller that computed it.
string source

# Law that computed it ("kappa_u", ..., "kappa_0"; see SupervisorStatus.active_law).
string law

# Real time: the controller's prediction of its next commands (the torque for samples
# sample+1, sample+2, ..., from the model stepped with this torque and its law), for the driver
# to apply in order while the commands of those samples are missing or late; each is within the
# torque limit; NaN ends it; empty in lockstep (never used there). (Added in issue 10: the
# type hash changed; bags recorded before it hold the older TorqueCommand.)
float64[] horizon
