# Status of the torque guard, published every sample of the loop clock.
#
# header.stamp is the stamp of the command this status refers to (t_k).
std_msgs/Header header

# Joint names, in the order of every per-joint array below.
string[] joint_names

# True while the software emergency stop allows torque (service ~/enable).
bool enabled

# Kind of intervention this sample: "none", "clip", "nan", "inf", "names", "length",
# "stale", "disabled", "startup", "shutdown".
string intervention

# Torque asked for by the controller [Nm] (NaN where the command was unusable).
float64[] torque_requested

# Torque sent to the device [Nm].
float64[] torque_sent

# Per-joint torque limits [Nm].
float64[] torque_limit

# Counters of interventions since start [samples].
uint64 count_clip
uint64 count_nan
uint64 count_inf
uint64 count_names
uint64 count_length
uint64 count_stale
uint64 count_disabled
uint64 count_startup
uint64 count_shutdown
uint64 count_valid

# Samples since the last valid command [samples of the loop clock].
uint32 samples_since_valid
