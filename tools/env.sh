# Source this file to get the workspace's environment: the Python environment of
# tools/setup_env.sh, ROS 2 Jazzy (from /opt/ros/jazzy or from the PyPI wheels), and the built
# workspace (install/) when it exists.
_haptic_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_haptic_ros="${HAPTIC_ROS_PREFIX:-/opt/ros/jazzy}"
if [[ -f "${_haptic_ros}/setup.bash" ]]; then
  # shellcheck disable=SC1091
  . "${_haptic_ros}/setup.bash"
fi
# shellcheck disable=SC1091
. "${_haptic_root}/.venv/bin/activate"
if [[ ! -f "${_haptic_ros}/setup.bash" ]]; then
  # Work-around 1: the wheels' ament and CMake packages live in the virtual environment.
  export AMENT_PREFIX_PATH="${VIRTUAL_ENV}${AMENT_PREFIX_PATH:+:${AMENT_PREFIX_PATH}}"
  export CMAKE_PREFIX_PATH="${VIRTUAL_ENV}${CMAKE_PREFIX_PATH:+:${CMAKE_PREFIX_PATH}}"
fi
_haptic_install="${HAPTIC_INSTALL_BASE:-${_haptic_root}/install}"
if [[ -f "${_haptic_install}/local_setup.sh" ]]; then
  # shellcheck disable=SC1091
  COLCON_CURRENT_PREFIX="${_haptic_install}" . "${_haptic_install}/local_setup.sh"
  # The lab commands by name (haptic_ctl, haptic_monitor, haptic_experiment, udp_sim_target).
  export PATH="${_haptic_install}/hil_bridge/lib/hil_bridge${PATH:+:${PATH}}"
fi
# DDS discovery stays on this machine unless a lab asks for more (docs/architecture.md, "Isolation: graphs kept apart"):
# a graph on another host is not heard, whatever its domain.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
unset _haptic_root _haptic_ros _haptic_install
