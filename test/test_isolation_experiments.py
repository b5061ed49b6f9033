"""Two experiments at once on one machine: each gets exactly the result it gets alone.

Before graphs were isolated, the second of two concurrent in-process runs heard the first one's
messages (same domain, same discovery range): one reported a force error of 26.8 % instead of
14.3 %, the other timed out. Here the same scenario runs alone, then twice at once as separate
``haptic_experiment`` processes, and every figure of every point must be equal to the last bit
(wall-clock times aside). The device waits up to 60 s of wall time for each command here (1 s by
default), so that a loaded machine cannot turn a slow answer into a missed command: what is
compared is what the graphs heard, not how fast the machine was.
"""

from __future__ import annotations

import json
import subprocess

import pytest
import yaml

from haptic_common.testing import installed

SCENARIO = 'slow_motion'


def _strip_wall(value):
    """The metrics without the wall-clock figures, which depend on the machine's load."""
    if isinstance(value, dict):
        return {k: _strip_wall(v) for k, v in value.items()
                if 'wall' not in k and k not in ('params_dir',)}
    if isinstance(value, list):
        return [_strip_wall(v) for v in value]
    return value


def _scenario(tmp_path):
    """The shipped scenario with a command timeout no load reaches."""
    from hil_bridge.workbench.scenario import scenario_dir

    data = yaml.safe_load((scenario_dir() / f'{SCENARIO}.yaml').read_text())
    data['params']['haptic_device']['command_timeout'] = 60.0
    path = tmp_path / f'{SCENARIO}.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def _start(exe, scenario, out):
    return subprocess.Popen([str(exe), 'run', str(scenario), '--short', '--out', str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _finish(proc, out):
    output, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, output
    metrics = json.loads((out / 'metrics.json').read_text())
    return _strip_wall(metrics['points'])


def test_two_concurrent_experiments_get_their_results_alone(tmp_path):
    (exe,) = installed('hil_bridge', 'haptic_experiment', on_missing=pytest.fail)
    scenario = _scenario(tmp_path)
    alone = _finish(_start(exe, scenario, tmp_path / 'alone'), tmp_path / 'alone')
    first = _start(exe, scenario, tmp_path / 'first')
    second = _start(exe, scenario, tmp_path / 'second')
    got_first = _finish(first, tmp_path / 'first')
    got_second = _finish(second, tmp_path / 'second')
    assert alone[0]['run']['missed_commands'] == 0
    assert got_first == alone
    assert got_second == alone
