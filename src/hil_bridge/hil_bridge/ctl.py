"""``haptic_ctl``: what a lab session needs from the command line, with or without ros2cli.

::

    haptic_ctl run PKG EXECUTABLE [ARGS...]   # what `ros2 run` does: the installed executable
    haptic_ctl nodes                          # the nodes of the graph
    haptic_ctl ready                          # does every node answer ~/ready (matched)?
    haptic_ctl start [NODE] [--no-wait-ready] # ~/start of haptic_device (or udp_rig), once
                                              # every node with ~/ready answers ready
    haptic_ctl estop                          # torque_guard ~/enable false: zero torque
    haptic_ctl enable                         # torque_guard ~/enable true
    haptic_ctl param list NODE
    haptic_ctl param get NODE NAME
    haptic_ctl param set NODE NAME VALUE      # a refusal prints the node's reason, exit 1
    haptic_ctl hz TOPIC [--seconds S]         # are samples flowing? messages and rate

Exit status: 0 done, 1 refused by the node, 2 not reachable or bad arguments. Every command that
talks to the graph waits up to ``--timeout`` seconds (default 10) for the nodes to be discovered.
``--namespace NS`` (before the command) talks to the graph in namespace ``NS``: relative node
names and topics (``torque_guard``, ``joint_states``) resolve in it; absolute ones stay as given.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

__all__ = ['main', 'executable_path']


def executable_path(package: str, executable: str) -> Path:
    """``<prefix>/lib/<package>/<executable>`` of an installed package (as ``ros2 run`` finds it).

    Raises:
        FileNotFoundError: the package or the executable is not installed.
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise FileNotFoundError(f'package {package!r} is not installed (is the workspace built '
                                'and its environment sourced?)') from None
    path = prefix / 'lib' / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        found = sorted(p.name for p in (prefix / 'lib' / package).glob('*')) if (
            prefix / 'lib' / package).is_dir() else []
        raise FileNotFoundError(f'no executable {executable!r} in package {package!r}; it has: '
                                f'{", ".join(found) or "none"}')
    return path


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='haptic_ctl', description='Lab commands for the haptic workstation without ros2cli.',
        epilog='Exit status: 0 done, 1 refused by the node, 2 not reachable or bad arguments.')
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='seconds to wait for nodes and answers (default 10)')
    parser.add_argument('--namespace', default='/',
                        help='namespace of the graph: relative node and topic names resolve in '
                             'it (default /)')
    # --timeout is also accepted after the subcommand (haptic_ctl hz TOPIC --timeout 30).
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('--timeout', type=float, default=argparse.SUPPRESS,
                        help='seconds to wait for nodes and answers (default 10)')
    sub = parser.add_subparsers(dest='command', required=True)

    def add(name, **kw):
        return sub.add_parser(name, parents=[common], **kw)

    run = sub.add_parser('run', help='run an installed executable, as `ros2 run` does')
    run.add_argument('package')
    run.add_argument('executable')
    run.add_argument('args', nargs=argparse.REMAINDER)
    add('nodes', help='list the nodes of the graph')
    add('ready', help="every node's ~/ready: are its subscriptions and publishers matched?")
    start = add('start', help='start the loop: ~/start of haptic_device or udp_rig, once every '
                'node with ~/ready answers ready')
    start.add_argument('node', nargs='?', default=None)
    start.add_argument('--no-wait-ready', action='store_true',
                       help='call ~/start without asking the nodes ~/ready first')
    for name, text in (('estop', 'emergency stop: torque_guard ~/enable false (zero torque)'),
                       ('enable', 'torque_guard ~/enable true')):
        cmd = add(name, help=text)
        cmd.add_argument('--guard', default='torque_guard')
    param = add('param', help='list, get or set parameters of a node')
    psub = param.add_subparsers(dest='action', required=True)
    psub.add_parser('list', parents=[common]).add_argument('node')
    get = psub.add_parser('get', parents=[common])
    get.add_argument('node')
    get.add_argument('name')
    put = psub.add_parser('set', parents=[common])
    put.add_argument('node')
    put.add_argument('name')
    put.add_argument('value')
    hz = add('hz', help='count the messages of a topic: are samples flowing?')
    hz.add_argument('topic')
    hz.add_argument('--seconds', type=float, default=2.0)
    hz.add_argument('--min-rate', type=float, default=0.0,
                    help='exit 1 below this rate [Hz] (for scripts)')
    return parser


def _graph(args):
    import rclpy
    from rclpy.node import Node

    from hil_bridge.graph_client import GraphClient

    rclpy.init()
    node = Node(f'haptic_ctl_{os.getpid()}', namespace=args.namespace)
    return rclpy, node, GraphClient(node)


def _talk(args) -> int:
    from hil_bridge.graph_client import GraphClientError, format_value

    rclpy, node, client = _graph(args)
    timeout = args.timeout
    try:
        if args.command == 'nodes':
            for name in client.stable_nodes(timeout):
                print(name)
            return 0
        if args.command == 'ready':
            try:
                result = client.wait_ready(timeout=timeout)
            except GraphClientError as exc:
                print(f'not ready: {exc}')
                return 1
            print(f"ready: {', '.join(result['nodes'])} ({result['wall_s']:.1f} s)")
            return 0
        if args.command == 'start':
            if not args.no_wait_ready:
                try:
                    client.wait_ready(timeout=timeout)
                except GraphClientError as exc:
                    print(f'start refused, graph not ready: {exc}')
                    return 1
            ok, message = client.start(args.node, timeout=timeout)
            print(f'start: {message}' if ok else f'start refused: {message}')
            return 0 if ok else 1
        if args.command in ('estop', 'enable'):
            ok, message = client.enable(args.command == 'enable', args.guard, timeout=timeout)
            print(message if ok else f'refused: {message}')
            return 0 if ok else 1
        if args.command == 'hz':
            n, span = client.count_messages(args.topic, args.seconds, timeout=timeout)
            rate = (n - 1) / span if n > 1 and span > 0 else 0.0
            print(f'{args.topic}: {n} messages in {span:.2f} s, {rate:.1f} Hz')
            return 0 if n > 0 and rate >= args.min_rate else 1
        if args.action == 'list':
            for name in client.list_parameters(args.node, timeout):
                print(name)
            return 0
        if args.action == 'get':
            value = client.get_parameters(args.node, [args.name], timeout)[args.name]
            if value is None:
                print(f'{args.node} has no parameter {args.name!r}', file=sys.stderr)
                return 1
            print(f'{args.name}: {format_value(value)}')
            return 0
        ok, reason = client.set_parameter(args.node, args.name, args.value, timeout)
        if ok:
            value = client.get_parameters(args.node, [args.name], timeout)[args.name]
            print(f'set {args.name}: {format_value(value)}')
            return 0
        print(f'refused: {reason}')
        return 1
    except GraphClientError as exc:
        print(f'haptic_ctl: {exc}', file=sys.stderr)
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``haptic_ctl``."""
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    if args.command == 'run':
        try:
            path = executable_path(args.package, args.executable)
        except FileNotFoundError as exc:
            print(f'haptic_ctl run: {exc}', file=sys.stderr)
            return 2
        os.execv(str(path), [str(path), *args.args])
    try:
        return _talk(args)
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
