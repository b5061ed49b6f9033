# Internal state of a haptic controller at one sample.
#
# header.stamp is the stamp of the input sample the torque was computed from (t_k).
std_msgs/Header header

# Controller variant, e.g. "open_loop", "force_feedback", "model_based", "admittance".
string variant

# Joint names, in the order of every per-joint array below (["joint1", "joint2"]).
string[] joint_names

# Torque the law computed, before any limit [Nm].
float64[] torque_computed

# Torque published on /torque_cmd [Nm] (after the controller's own clipping, if any).
float64[] torque_sent

# Names of the terms the computed torque is the sum of, e.g. ["environment", "inertia",
# "coriolis", "friction", "force_feedback"].
string[] term_names

# The terms, row-major: term i of joint j is terms[i * len(joint_names) + j] [Nm].
float64[] terms

# Cartesian force the law asks the device to display, base_link [N].
geometry_msgs/Vector3 force_command

# True for a joint whose computed torque exceeds the motor limit (the guard will clip it).
bool[] saturation_predicted

# Wall-clock time from the arrival of the newest input of this stamp to the publication of the
# torque [s].
float64 loop_latency

# Age of the state used, in samples of the loop clock (0 in lockstep).
int32 input_age_samples

# Smallest singular value of the Jacobian at the current configuration [m].
float64 jacobian_sigma_min

# True when the damped least-squares inverse of the Jacobian was active this sample.
bool singularity_guard_active

# Names and truth of stability or passivity conditions the controller evaluates for its current
# parameters (admittance: the conditions of Keemink et al. 2018; positive feedback: m_c < m_m + m_h).
string[] condition_names
bool[] condition_holds

# Time-domain passivity observer at the device port (Hannaford and Ryu 2002): energy absorbed by
# the controller side, E_obs = -sum (tau_m(k-1) + tau_m(k)) / 2 . (q(k) - q(k-1)) [J]; the port is
# passive while it is >= 0.
float64 passivity_energy

# The passivity controller (parameter passivity_control) added damping this sample.
bool passivity_control_active

# Its variable joint damping alpha = -E_obs / (T |qd|^2), capped [N m s/rad].
float64 passivity_damping

# Energy the passivity controller has dissipated so far (alpha |qd|^2 T summed) [J].
float64 passivity_dissipated_energy
