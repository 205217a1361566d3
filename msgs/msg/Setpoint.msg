# Target equilibrium of the NMPC in unified mode (seed 004), published by `pendubot setpoint`
# and taken by the controller node that computes law "nmpc".

# stamp: time the setpoint was sent. frame_id: unused (empty).
std_msgs/Header header

# Name of the equilibrium ("down_down", "down_up", "up_up", "up_down", "forced_up_plus",
# "forced_up_minus", "forced_down_plus", "forced_down_minus"); empty: use phi1, phi2.
string name

# Explicit target angles (rad; phi1 from the upward vertical, phi2 relative), used when name
# is empty. Link 2 must be vertical (sin(phi1 + phi2) = 0).
float64 phi1
float64 phi2
