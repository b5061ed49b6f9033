"""haptic_experiment --namespace: an in-process run under a namespace gets the run without one.

Every node of the run is created in the namespace (its topics, services and the bag's topics
under it); the lockstep results must be those of the same run in no namespace, to the last bit
(wall-clock figures aside).
"""

from __future__ import annotations

import json

import pytest
import yaml

from hil_bridge.workbench import experiment
from hil_bridge.workbench.scenario import ScenarioError

SCENARIO = 'slow_motion'


def _strip_wall(value):
    if isinstance(value, dict):
        return {k: _strip_wall(v) for k, v in value.items() if 'wall' not in k and k != 'bag'}
    if isinstance(value, list):
        return [_strip_wall(v) for v in value]
    return value


def _run(out, *extra):
    code = experiment.main(['run', SCENARIO, '--short', '--no-plots', '--out', str(out), *extra])
    assert code == 0
    return json.loads((out / 'metrics.json').read_text())['points']


def _bag_topics(out):
    (bag,) = sorted((out / 'bags').iterdir())
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {t['topic_metadata']['name'] for t in meta['topics_with_message_count']}


def test_a_run_in_a_namespace_gets_the_run_without_one(tmp_path):
    alone = _run(tmp_path / 'alone')
    spaced = _run(tmp_path / 'arm1', '--namespace', 'arm1')
    assert alone[0]['run']['missed_commands'] == 0
    assert _strip_wall(spaced) == _strip_wall(alone)
    topics = _bag_topics(tmp_path / 'arm1')
    assert {'/arm1/joint_states', '/arm1/device/ground_truth', '/clock'} <= topics
    assert '/joint_states' not in topics
    assert '/joint_states' in _bag_topics(tmp_path / 'alone')


@pytest.mark.parametrize(('extra', 'message'), [
    (['--namespace', 'arm 1'], "namespace 'arm 1' refused"),
    (['--namespace', '/arm1', '--processes'], 'a namespace is for in-process runs'),
])
def test_a_bad_namespace_is_refused_with_the_reason(tmp_path, capsys, extra, message):
    code = experiment.main(['run', SCENARIO, '--short', '--no-plots', '--out',
                            str(tmp_path / 'out'), *extra])
    assert code == 2
    assert message in capsys.readouterr().err


def test_check_namespace():
    assert experiment.check_namespace(None) is None
    assert experiment.check_namespace('arm1') == '/arm1'
    assert experiment.check_namespace('/a/b') == '/a/b'
    with pytest.raises(ScenarioError, match='refused'):
        experiment.check_namespace('/a//b')
