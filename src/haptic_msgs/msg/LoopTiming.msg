# Timing of the device loop, published every sample.
std_msgs/Header header

# "lockstep" or "realtime".
string clock_mode

# Sample index k since start.
uint64 sample

# Lockstep: commands that did not arrive within the timeout [count].
uint64 missed_commands

# Realtime: steps started later than their deadline [count], and the lateness of this step [s].
uint64 deadline_misses
float64 lateness

# Age of the command applied this sample, in samples of the loop clock (0 = computed from the
# state of the previous sample, as in lockstep; -1 = no command yet).
int64 command_age_samples

# Commands refused (unexpected stamp, wrong joint names or length) [count].
uint64 refused_commands
