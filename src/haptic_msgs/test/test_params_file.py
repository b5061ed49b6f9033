"""load_params_file reads a params file's sections as ROS 2 does: wildcards, namespaces, order.

The reference is rcl itself: the same file is given to a context's ``--ros-args --params-file``
(with ``-r __ns:=...``) and the parameters a node is started with are compared.
"""

from __future__ import annotations

import pytest
import rclpy
from rclpy.node import Node

from haptic_common.ros_util import load_params_file, params_section_matches

FILE = """\
/**/haptic_device:
  ros__parameters:
    seed: 3
    a: 1
/**:
  ros__parameters:
    seed: 5
    b: 1
/arm1/haptic_device:
  ros__parameters:
    c: 1
    b: 2
/*/haptic_device:
  ros__parameters:
    d: 1
    c: 3
haptic_device:
  ros__parameters:
    e: 1
    group:
      f: 2.5
/**/arm1/haptic_device:
  ros__parameters:
    g: [1.0, 2.0]
/**/virtual_env:
  ros__parameters:
    h: 1
"""


@pytest.mark.parametrize(('section', 'namespace', 'expected'), [
    ('/**', '/', True), ('**', '/arm1', True),
    ('/**/haptic_device', '/', True), ('/**/haptic_device', '/arm1/left', True),
    ('haptic_device', '/', True), ('/haptic_device', '/', True),
    ('haptic_device', '/arm1', False), ('/haptic_device', '/arm1', False),
    ('/arm1/haptic_device', '/arm1', True), ('/arm1/haptic_device', '/', False),
    ('/arm1/haptic_device', '/arm2', False), ('/*/haptic_device', '/arm1', True),
    ('/*/haptic_device', '/', False), ('/*/haptic_device', '/a/b', False),
    ('/**/virtual_env', '/arm1', False), ('/arm*/haptic_device', '/arm7', True),
])
def test_section_matches_as_ros_names_them(section, namespace, expected):
    assert params_section_matches(section, 'haptic_device', namespace) is expected


def _by_rcl(path, namespace, monkeypatch):
    """The parameters rcl gives ``haptic_device`` in ``namespace`` from ``path``."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')  # this node hears nothing
    args = ['--ros-args', '--params-file', str(path)]
    if namespace != '/':
        args += ['-r', f'__ns:={namespace}']
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=args)
    try:
        node = Node('haptic_device', context=ctx,
                    automatically_declare_parameters_from_overrides=True)
        try:
            return {n: p.value for n, p in node._parameters.items()
                    if n not in ('use_sim_time', 'start_type_description_service')}
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('namespace', ['/', '/arm1', '/arm2'])
def test_load_params_file_gives_what_rcl_gives(tmp_path, monkeypatch, namespace):
    path = tmp_path / 'p.yaml'
    path.write_text(FILE)
    ours = {p.name: p.value for p in load_params_file(path, 'haptic_device', namespace)}
    theirs = _by_rcl(path, namespace, monkeypatch)
    assert ours == {k: list(v) if not isinstance(v, str | int | float) else v
                    for k, v in theirs.items()}
    # the order of the file: the later section wins
    assert ours['seed'] == 5
    expected = {'/': {'e', 'a'}, '/arm1': {'c', 'd', 'g'}, '/arm2': {'d'}}[namespace]
    assert expected <= set(ours)


def test_bare_names_are_the_root_namespace_only(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('haptic_device:\n  ros__parameters:\n    seed: 3\n')
    assert [p.value for p in load_params_file(path, 'haptic_device')] == [3]
    assert load_params_file(path, 'haptic_device', '/arm1') == []


def test_a_file_that_is_not_a_mapping_is_refused(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('- 1\n- 2\n')
    with pytest.raises(ValueError, match='maps node names'):
        load_params_file(path, 'haptic_device')
