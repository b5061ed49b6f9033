"""``haptic_ctl ready`` and ``haptic_ctl start`` on a graph in another process (the workstation).

``start`` asks every node with ``~/ready`` first (haptic_common.readiness) and starts the device
only once all answer ready; without a graph it refuses, saying that no node answered.
"""

from __future__ import annotations

import subprocess

import pytest
from graph_util import lockstep_workstation_params
from sensor_msgs.msg import JointState

from haptic_common.isolation import process_environ, reserve_domain
from haptic_common.testing import NodeHarness, RosProcess, installed

LOOP = ['/force_sensor', '/haptic_device', '/impedance_controller', '/torque_guard',
        '/virtual_env']


def _ctl(*args: str, timeout: float = 60.0, env=None) -> subprocess.CompletedProcess:
    (exe,) = installed('hil_bridge', 'haptic_ctl', on_missing=pytest.skip)
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=timeout,
                          env=env)


def test_ready_without_a_graph_refuses_and_names_why():
    # a domain of its own: the session's may still list the nodes of an earlier test
    with reserve_domain() as lease:
        res = _ctl('--timeout', '3', 'start', env=process_environ(lease.domain_id))
    assert res.returncode == 1, res
    assert 'not ready' in res.stdout and 'no node with a ~/ready service' in res.stdout


def test_start_waits_for_every_node_ready_then_starts(tmp_path):
    (exe,) = installed('hil_bridge', 'workstation', on_missing=pytest.skip)
    params = lockstep_workstation_params(tmp_path)
    with NodeHarness() as h, RosProcess(exe, params_file=params) as proc:
        states = h.record(JointState, '/joint_states')
        ready = _ctl('--timeout', '30', 'ready')
        assert ready.returncode == 0, ready
        assert ready.stdout.startswith('ready: ' + ', '.join(LOOP)), ready.stdout
        start = _ctl('--timeout', '30', 'start')
        assert start.returncode == 0, start
        assert start.stdout.startswith('start: '), start.stdout
        h.spin_until(lambda: len(states) >= 20, timeout=30.0, process=proc,
                     message=lambda: f'{len(states)} samples')
        assert proc.stop() == 0, proc.output
