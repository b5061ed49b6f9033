"""Every installed node refuses a bad parameter at start with one line and exit status 1.

Each executable is started the way ``ros2 run`` starts it, with one parameter outside what its
descriptor or its core allows; the process must exit 1, print no Python traceback, and print
exactly one line of its own, naming the parameter and what is allowed.
"""

import subprocess

import pytest

from haptic_common.testing import installed

# (package, executable, parameter override, words the line must hold)
CASES = [
    ('haptic_device_sim', 'device_node', 'clock_mode:=fast', ('clock_mode', 'lockstep')),
    ('haptic_controllers', 'impedance_node', 'sample_rate:=-5.0', ('sample_rate', 'Min: 50.0')),
    ('haptic_controllers', 'admittance_node', 'sample_rate:=1e9', ('sample_rate', 'Max')),
    ('virtual_env', 've_node', 'sample_rate:=0.0', ('sample_rate', 'Min')),
    ('hil_bridge', 'force_sensor_node', 'sample_rate:=[1.0]', ('sample_rate', 'DOUBLE')),
    ('hil_bridge', 'torque_guard_node', 'sample_rate:=-1.0', ('sample_rate', 'range')),
    ('hil_bridge', 'recorder_node', 'discovery_period:=0.0', ('discovery_period', 'Min')),
    ('hil_bridge', 'udp_rig_node', 'auth_key_file:=/nonexistent/key', ('key file', 'cannot read')),
    ('hil_bridge', 'udp_rig_node', 'local_address:=192.0.2.1', ('cannot bind', 'local_address')),
]


def test_bad_parameter_at_start_is_one_line_and_exit_1(tmp_path):
    procs = []
    for package, exe_name, override, words in CASES:
        (exe,) = installed(package, exe_name, on_missing=pytest.fail)
        procs.append((exe_name, override, words, subprocess.Popen(
            [str(exe), '--ros-args', '-p', override, '-p', f'output:={tmp_path / exe_name}'
             if exe_name == 'recorder_node' else 'use_sim_time:=false'],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)))
    for exe_name, override, words, proc in procs:
        try:
            out, err = proc.communicate(timeout=60.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail(f'{exe_name} -p {override} still runs: {proc.communicate()}')
        where = f'{exe_name} -p {override}:\n{out}{err}'
        assert proc.returncode == 1, where
        assert 'Traceback' not in err + out, where
        ours = [line for line in err.splitlines() if line.startswith(f'{exe_name}: ')]
        assert len(ours) == 1, where
        for word in words:
            assert word in ours[0], where
