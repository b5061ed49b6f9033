"""Benchmark of the simulated device (haptic_device_sim).

Prints:
- the core's cost per sample (DeviceSimulator.update at 1 kHz, default parameters: hand gripping,
  Coulomb friction, sensor noise), and of its parts (plant integration, sensing);
- simulated seconds per wall second of the device node in lockstep with a minimal echo controller
  (answers every /joint_states with a constant torque of the same stamp) in the same process,
  EventsExecutor, at 1 kHz.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import rclpy
from haptic_msgs.msg import AnalogReading, DeviceGroundTruth, LoopTiming
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from haptic_common.isolation import init_context
from haptic_common.lockstep import LockstepGraph
from haptic_common.ros_util import load_params_file
from haptic_device_sim.device import DeviceConfig, DeviceSimulator
from haptic_device_sim.device_node import DeviceNode

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'src' / 'haptic_device_sim' / 'config' / 'device.yaml'
CORE_SAMPLES = 5000
GRAPH_SAMPLES = 5000
REPEATS = 3
TOPICS = (
    ('/clock', Clock),
    ('/joint_states', JointState),
    ('/force_sensor/raw', AnalogReading),
    ('/device/ground_truth', DeviceGroundTruth),
    ('/device/timing', LoopTiming),
)


class EchoController(Node):
    """Minimal controller: a constant torque, stamped with the state it answers."""

    def __init__(self, **kwargs) -> None:
        super().__init__('echo_controller', **kwargs)
        self.pub = self.create_publisher(JointState, 'device/torque_cmd', 10)
        self.create_subscription(JointState, 'joint_states', self.on_state, 10)
        self.cmd = JointState()
        self.cmd.name = ['joint1', 'joint2']
        self.cmd.effort = [1.0, 0.1]

    def on_state(self, msg: JointState) -> None:
        """Answer the state of t_k with the command of t_k."""
        self.cmd.header.stamp = msg.header.stamp
        self.pub.publish(self.cmd)


def best_of(fn, repeats: int = REPEATS) -> float:
    """Smallest of ``repeats`` timings (the least disturbed by other load)."""
    return min(fn() for _ in range(repeats))


def core_cost() -> None:
    """Print the core's cost per sample."""
    sim = DeviceSimulator(DeviceConfig())
    sim.reset()
    tau = np.array([1.0, 0.1])

    def whole() -> float:
        t0 = time.perf_counter()
        for _ in range(CORE_SAMPLES):
            sim.update(tau, 1e-3)
        return (time.perf_counter() - t0) / CORE_SAMPLES

    def plant() -> float:
        t0 = time.perf_counter()
        for _ in range(CORE_SAMPLES):
            sim.plant.update(tau, 1e-3, sim.hand.force)
        return (time.perf_counter() - t0) / CORE_SAMPLES

    def sensing() -> float:
        t0 = time.perf_counter()
        for _ in range(CORE_SAMPLES):
            sim._measure(1e-3, 0)
        return (time.perf_counter() - t0) / CORE_SAMPLES

    w, p, s = best_of(whole), best_of(plant), best_of(sensing)
    print(f'core: {w * 1e6:.1f} us per sample ({1e-3 / w:.1f}x real time at 1 kHz); '
          f'plant {p * 1e6:.1f} us, sensing {s * 1e6:.1f} us (substeps={sim.plant.substeps})')
    sim_free = DeviceSimulator(DeviceConfig(grip=False, coulomb_friction=(0.0, 0.0),
                                            noise_std_v=0.0))
    sim_free.reset()
    t0 = time.perf_counter()
    for _ in range(CORE_SAMPLES):
        sim_free.update(tau, 1e-3)
    free = (time.perf_counter() - t0) / CORE_SAMPLES
    print(f'core without hand, Coulomb friction and noise: {free * 1e6:.1f} us per sample')


def graph_rate(record_all: bool) -> None:
    """Print the lockstep rate of device + echo (``record_all``: a subscriber on every topic)."""
    ctx = init_context()  # discovery off: no other graph on the machine is heard
    try:
        device = DeviceNode(context=ctx, parameter_overrides=load_params_file(CONFIG,
                                                                              'haptic_device'))
        echo = EchoController(context=ctx)
        with LockstepGraph([device, echo], context=ctx) as graph:
            if record_all:
                for topic, msg_type in TOPICS:
                    graph.probe(topic, msg_type)
            graph.wait_for_matched(10.0)
            graph.run(500)
            t0 = time.perf_counter()
            graph.run(GRAPH_SAMPLES, timeout=600.0)
            wall = time.perf_counter() - t0
        what = 'every device topic recorded' if record_all else 'no other subscriber'
        print(f'lockstep device + echo controller, one process, 1 kHz, {what}: '
              f'{GRAPH_SAMPLES / 1000 / wall:.2f} simulated s per wall s '
              f'({wall / GRAPH_SAMPLES * 1e6:.0f} us per sample; missed commands '
              f'{device.missed_commands}, refused {device.refused_commands})')
        echo.destroy_node()
        device.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def main() -> None:
    """Run the benchmarks."""
    core_cost()
    graph_rate(record_all=False)
    graph_rate(record_all=True)


if __name__ == '__main__':
    main()
