# Ground truth of the simulated device at sample t_k, for analysis only: no node of the control
# loop may subscribe to it. header.frame_id is "base_link".
std_msgs/Header header

# Joint names (["joint1", "joint2"]).
string[] joint_names

# True (unquantized) joint position [rad], velocity [rad/s] and acceleration [rad/s^2].
float64[] position
float64[] velocity
float64[] acceleration

# Torque the motors actually apply after lag, quantization and saturation [Nm].
float64[] motor_torque

# Friction torque acting on each joint [Nm].
float64[] friction_torque

# Tool point position [m], velocity [m/s] and acceleration [m/s^2] in base_link.
geometry_msgs/Point tool_position
geometry_msgs/Vector3 tool_velocity
geometry_msgs/Vector3 tool_acceleration

# True interaction force that the device applies to the hand, base_link [N] (equal and opposite to
# the force of the hand on the device).
geometry_msgs/Vector3 interaction_force

# Voluntary (intended) hand position of the operator model, base_link [m].
geometry_msgs/Point hand_target

# True while the operator grips the handle.
bool grip
