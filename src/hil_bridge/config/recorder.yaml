# recorder (executable recorder_node): rosbag2 recording (MCAP, metadata version 9) of the loop.
#   ros2 run hil_bridge recorder_node --ros-args --params-file recorder.yaml -p output:=run1
recorder:
  ros__parameters:
    output: recording            # bag folder to create [path] (must not exist)
    storage: mcap                # mcap | sqlite3
    queue_size: 100000           # [messages] between reception and disk; beyond: dropped, counted
    subscription_depth: 1000     # [messages] reliable keep-last depth of the recording subscriptions
    discovery_period: 0.5        # [s] wall clock: look for late topics and new nodes' parameters
    topics: [/clock, joint_states, force_sensor/raw, force_sensor/wrench, virtual_env/wrench,
             virtual_env/state, torque_cmd, device/torque_cmd, device/ground_truth,
             device/timing, torque_guard/status, impedance_controller/state,
             admittance_controller/state, operator/target, operator/wrench, /parameter_events]
