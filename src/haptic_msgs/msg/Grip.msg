# The operator's grip on the handle, as a handle switch (or dead-man) reports it.
#
# Published when the state changes and with the first sample. header.stamp is the stamp of the
# first sample the state holds for; the simulated device publishes it before that sample's
# joint_states, so a controller in the same process applies it to that very sample.
std_msgs/Header header

# True while the hand holds the handle.
bool grip
