"""A recording survives its recorder: SIGKILL, then `haptic_experiment recover`; a full disk."""

import errno
import re
import signal
import subprocess
import time

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from haptic_common.ros_util import ns_to_stamp
from haptic_common.testing import NodeHarness, RosProcess, installed
from hil_bridge.recorder import CHUNK_PERIOD_S, BagRecorder, haptic_typestore
from hil_bridge.workbench.analysis import AnalysisError, load_bag
from hil_bridge.workbench.bag_recovery import RecoveryError, recover_bag

MS = 1_000_000
RATE_HZ = 500.0


def _cdr(store, k):
    js = store.types['sensor_msgs/msg/JointState']
    header = store.types['std_msgs/msg/Header']
    time_ = store.types['builtin_interfaces/msg/Time']
    msg = js(header=header(stamp=time_(sec=0, nanosec=k * MS), frame_id=''),
             name=['joint1', 'joint2'], position=np.array([float(k), 0.0]),
             velocity=np.zeros(2), effort=np.zeros(2))
    return bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


def test_recorder_killed_bag_recovered_with_bounded_loss(tmp_path):
    exe, = installed('hil_bridge', 'recorder_node', on_missing=pytest.fail)
    tool, = installed('hil_bridge', 'haptic_experiment', on_missing=pytest.fail)
    bag = tmp_path / 'run'
    with RosProcess(exe, ros_args=['-p', f'output:={bag}', '-p', 'topics:=[/joint_states]',
                                   '-p', 'discovery_period:=0.05']) as proc:
        with NodeHarness(io_name='recovery_probe') as h:
            pub = h.publisher(JointState, '/joint_states')
            h.spin_until(lambda: pub.get_subscription_count() > 0, timeout=60.0,
                         message='recorder did not subscribe', process=proc)
            k, t0 = 0, time.monotonic()
            while time.monotonic() - t0 < 1.5:  # 750 samples at 500 Hz
                k += 1
                msg = JointState(name=['joint1', 'joint2'], position=[float(k), 0.0])
                msg.header.stamp = ns_to_stamp(k * MS)
                pub.publish(msg)
                h.spin_for(1.0 / RATE_HZ, step=1.0 / RATE_HZ)
            proc.popen.send_signal(signal.SIGKILL)
            proc.popen.wait(timeout=10.0)
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(AnalysisError, match='not a rosbag2 bag'):
        load_bag(bag)
    # the documented command
    done = subprocess.run([str(tool), 'recover', str(bag)], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert 'recovered' in done.stdout
    rec = load_bag(tmp_path / 'run.recovered')
    got = rec.topics['/joint_states']['position'][:, 0].astype(int)
    # what was published, in order, without a gap, nothing altered (the first few may have
    # been published before the recorder's subscription was matched on its side: discovery is
    # one-sided for a moment, up to 0.5 s of samples here; the loss at the kill is bounded below)
    assert got.size > 0 and got[0] <= 0.5 * RATE_HZ
    np.testing.assert_array_equal(got, np.arange(got[0], got[0] + got.size))
    lost = k - int(got[-1])
    lost_s = lost / RATE_HZ
    print(f'recorder SIGKILL: {k} published, {got.size} recovered (from {got[0]}), {lost} lost '
          f'({lost_s:.3f} s of the loop; bound chunk period {CHUNK_PERIOD_S} s + queue)')
    assert lost_s <= CHUNK_PERIOD_S + 0.35  # chunk period, writer poll, DDS delivery, the kill
    # a second recovery into the same folder is refused with a clear error
    again = subprocess.run([str(tool), 'recover', str(bag)], capture_output=True, text=True,
                           timeout=60)
    assert again.returncode == 2 and 'exists already' in again.stderr


def test_full_disk_stops_the_recording_with_a_clear_error(tmp_path):
    store = haptic_typestore()
    bag = tmp_path / 'run'
    rec = BagRecorder(bag, {'/joint_states': 'sensor_msgs/msg/JointState'}, store,
                      chunk_period_s=0.02)
    rec.open()
    for k in range(1, 101):
        rec.put('/joint_states', k * MS, _cdr(store, k))
    assert rec.flush()
    time.sleep(0.1)  # a chunk period: the first 100 are in the file
    bio = rec._writer.storage.bio
    real_write = bio.write

    def full(data):
        raise OSError(errno.ENOSPC, 'No space left on device')

    bio.write = full
    for k in range(101, 301):
        rec.put('/joint_states', k * MS, _cdr(store, k))
        time.sleep(0.0005)
    deadline = time.monotonic() + 5.0
    while not rec.failed and time.monotonic() < deadline:
        time.sleep(0.01)
    assert rec.failed.startswith('disk full: No space left on device (') and str(bag) in rec.failed
    kept = int(re.search(r'(\d+) messages kept', rec.failed).group(1))
    assert kept >= 100 and f'haptic_experiment recover {bag}' in rec.failed
    assert not rec.put('/joint_states', 301 * MS, _cdr(store, 301))  # dropped, counted
    stats = rec.close()  # no exception: the loop never sees the disk
    assert stats['failed'] == rec.failed
    assert stats['total_received'] == 301
    assert stats['total_written'] + stats['total_dropped'] == 301
    assert stats['total_dropped'] >= 1
    bio.write = real_write
    # what reached the file before the disk filled up is recoverable
    report = recover_bag(bag)
    assert report.messages['/joint_states'] >= kept >= 100
    got = load_bag(report.output).topics['/joint_states']['position'][:, 0].astype(int)
    np.testing.assert_array_equal(got, np.arange(1, got.size + 1))


_LIMITED = '''
import json, resource, sys, time
import numpy as np
from hil_bridge.recorder import BagRecorder, haptic_typestore
store = haptic_typestore()
js, header, time_ = (store.types[t] for t in ('sensor_msgs/msg/JointState', 'std_msgs/msg/Header',
                                              'builtin_interfaces/msg/Time'))
def cdr(k):
    msg = js(header=header(stamp=time_(sec=k // 1000, nanosec=(k % 1000) * 1000000), frame_id=''),
             name=['joint1', 'joint2'], position=np.array([float(k), 0.0]),
             velocity=np.zeros(2), effort=np.zeros(2))
    return bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
rec = BagRecorder(sys.argv[1], {'/joint_states': 'sensor_msgs/msg/JointState'}, store,
                  chunk_period_s=0.02)
rec.open()
# what prlimit does to the recorder process in the process fault suite: a file cannot grow
resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, resource.RLIM_INFINITY))
for k in range(1, 3001):
    rec.put('/joint_states', k * 1000000, cdr(k))
    time.sleep(0.0002)
    if rec.failed:
        break
assert not rec.put('/joint_states', 3001 * 1000000, cdr(3001))  # dropped from now on
rec.flush()
print(json.dumps(rec.close()))
'''


def test_a_file_size_limit_stops_the_recording_with_what_happened(tmp_path):
    # EFBIG (RLIMIT_FSIZE, as prlimit sets it in the process fault suite), in a process of its
    # own: "file size limit reached", the bag, and the messages kept, not "write failed".
    import json
    import sys

    bag = tmp_path / 'limited'
    done = subprocess.run([sys.executable, '-c', _LIMITED, str(bag)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    stats = json.loads(done.stdout.splitlines()[-1])
    failed = stats['failed']
    assert failed.startswith(f'file size limit reached: File too large ({bag}); '), failed
    kept = int(re.search(r'(\d+) messages kept', failed).group(1))
    assert 0 < kept <= stats['total_written'] and stats['total_dropped'] > 0
    assert stats['kept'] == kept
    report = recover_bag(bag)
    assert report.messages['/joint_states'] >= kept


def test_recover_refuses_what_is_not_a_bag(tmp_path):
    with pytest.raises(RecoveryError, match='no .mcap'):
        recover_bag(tmp_path)
    (tmp_path / 'x.mcap').write_bytes(b'not mcap')
    with pytest.raises(RecoveryError, match='not an MCAP'):
        recover_bag(tmp_path)
