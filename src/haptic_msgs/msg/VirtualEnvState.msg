# State of the virtual environment (VE) at one sample.
#
# header.stamp is the stamp of the input sample it was computed from (t_k);
# header.frame_id is "base_link". Forces follow the project's sign convention: they are
# forces that the device applies to the operator's hand.
std_msgs/Header header

# Active VE model: "mbk", "two_spring" or "wall".
string model

# Virtual object position in base_link [m] (x, y; z = 0).
geometry_msgs/Point position

# Virtual object velocity in base_link [m/s].
geometry_msgs/Vector3 velocity

# Desired Cartesian acceleration of the tool in base_link [m/s^2]:
# xdd_d = M^-1 (F_hand - B xd - K (x - x0)) at the tool's state (model-based control).
geometry_msgs/Vector3 desired_acceleration

# Force the VE wants displayed to the hand at the tool's state, base_link [N].
geometry_msgs/Vector3 force

# Kinetic energy of the virtual object [J].
float64 kinetic_energy

# Potential energy stored in the VE springs [J].
float64 potential_energy

# True while the tool penetrates the virtual wall (always false for the other models).
bool contact

# Penetration depth along the wall normal [m] (0 outside the wall).
float64 penetration
