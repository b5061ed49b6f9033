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

# Samples stepped since start (= sample for the simulated device). In realtime a catch-up after a
# stall steps several samples in one go and publishes only the newest: those it did not publish
# are counted in samples_not_published (for the UDP rig: state frames lost on the link), so that
# samples_stepped = published + samples_not_published [count].
uint64 samples_stepped
uint64 samples_not_published

# Realtime: samples at which the applied command was older than the previous sample
# (command_age_samples > 0) [count].
uint64 late_commands

# Realtime: samples stepped with zero torque because the newest command was older than
# command_timeout [count].
uint64 command_timeouts
