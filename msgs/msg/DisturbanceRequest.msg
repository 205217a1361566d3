# Request to the (simulated) plant to inject a disturbance. Answered by a DisturbanceAck
# with the same id.

uint8 TORQUE_PULSE=0     # add value (N*m) to the joint's torque for duration (s)
uint8 VELOCITY_KICK=1    # add value (rad/s) to the joint's velocity once
uint8 ENCODER_OFFSET=2   # add value (encoder counts) to the joint's angle reading once
uint8 SENSOR_NOISE=3     # add Gaussian noise of std value (rad) to the joint's angle reading for duration (s)

# stamp: time the request was sent. frame_id: unused (empty).
std_msgs/Header header

# Request id chosen by the sender, echoed in the DisturbanceAck.
uint32 id

# One of the kinds above.
uint8 kind

# Joint: 1 (shoulder) or 2 (elbow).
uint8 joint

# Magnitude: torque (N*m), velocity change (rad/s), offset (counts) or noise std (rad),
# depending on kind.
float64 value

# Duration (s) for TORQUE_PULSE and SENSOR_NOISE; ignored by the one-shot kinds.
float64 duration

# Simulation time (s) at which to apply it; negative = as soon as possible.
float64 at
