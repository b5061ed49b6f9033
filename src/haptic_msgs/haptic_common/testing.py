"""Test scaffolding shared by the workstation's node tests (every package depends on this one).

Free of pytest and of module-level state:

* :class:`NodeHarness`: a private rclpy context (``rclpy.Context()``, so that tests share no
  global state), a ``SingleThreadedExecutor``, a test node ``io`` that plays the node's peers
  (:meth:`~NodeHarness.publisher`, :meth:`~NodeHarness.record`, :meth:`~NodeHarness.call`), and the
  spin loops every node test needs (:meth:`~NodeHarness.spin_until`,
  :meth:`~NodeHarness.spin_for`, :meth:`~NodeHarness.wait_for_matched`). :meth:`~NodeHarness.close`
  destroys every node and shuts the context down; the harness is also a context manager.
* :class:`RosProcess` and :func:`installed`: an installed executable started in its own process
  as ``ros2 run`` starts it (``<prefix>/lib/<package>/<exe> --ros-args --params-file ...``), with
  its output captured, and stopped with a signal (:meth:`RosProcess.stop`).
* :func:`private_context`: just a private, initialised context (for tests that build their own
  graph, e.g. with :class:`haptic_common.lockstep.LockstepGraph`).

A failed wait raises ``AssertionError`` with a message, so a test fails (not errors) on it.

Usage, a node test::

    from haptic_common.testing import NodeHarness

    class Harness(NodeHarness):
        def setup(self, overrides=()):
            self.node = self.add(ImpedanceNode, parameter_overrides=list(overrides))
            self.js = self.publisher(JointState, '/joint_states')
            self.torque = self.record(JointState, '/torque_cmd')
            self.wait_for_matched(self.js, self.node.pub_torque)

    @pytest.fixture
    def h():
        with Harness() as harness:             # closed after the test, even when it fails
            yield harness

    def test_x(h):
        h.js.publish(msg)
        h.spin_until(lambda: h.torque)         # AssertionError('timeout') after 5 s

An installed executable against a probe node::

    import pytest
    from haptic_common.testing import NodeHarness, RosProcess, installed

    exe, config = installed('virtual_env', 've_node', 'config/ve.yaml', on_missing=pytest.skip)
    with RosProcess(exe, params_file=config) as proc:
        with NodeHarness(io_name='ve_probe') as h:
            pub = h.publisher(JointState, '/joint_states')
            h.spin_until(lambda: h.matched(pub), timeout=60.0, process=proc)
            ...
        assert proc.stop(signal.SIGINT) == 0, proc.output
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import rclpy
from rclpy.client import Client
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription

from haptic_common.isolation import isolated_context

__all__ = ['NodeHarness', 'Received', 'RosProcess', 'installed', 'private_context']


@contextmanager
def private_context() -> Iterator[Context]:
    """A new ``rclpy.Context``, initialised, shut down when the block ends.

    Its discovery is off (:func:`haptic_common.isolation.isolated_context`): the nodes created
    in it hear each other and no other graph on this machine or network.

    Usage, a pytest fixture::

        @pytest.fixture
        def ctx():
            with private_context() as context:
                yield context
    """
    with isolated_context() as context:
        yield context


class Received(list):
    """Messages of one topic in their order of arrival: a ``list`` from :meth:`NodeHarness.record`.

    Attributes:
        subscription: the io node's subscription that fills the list (for matching).
    """

    subscription: Subscription


class NodeHarness:
    """A private context, an executor, the nodes under test and a test node ``io``.

    Subclasses create the nodes under test and their peers' endpoints in :meth:`setup` (which
    ``__init__`` calls with its arguments); if ``setup`` raises, the harness closes itself, so a
    failed construction leaves no context behind. A plain ``NodeHarness()`` is a probe: a context,
    an executor and the io node only.

    Args:
        *args: passed to :meth:`setup`.
        io_name: name of the io node (default: the class attribute ``io_name``).
        namespace: namespace of the io node and default namespace of the nodes created with
            :meth:`add` (default ``/``): the io node's relative topic and service names
            (``'joint_states'``, ``'haptic_device/start'``) are then the namespaced graph's.
        **kwargs: passed to :meth:`setup`.

    Attributes:
        context: the private rclpy context.
        executor: the ``SingleThreadedExecutor`` that spins every node of the harness.
        io: the test node; its publishers and subscriptions play the peers of the node under test.
        nodes: the nodes added with :meth:`add`, in their order of creation.
    """

    #: Default name of the io node.
    io_name = 'harness'
    #: Default timeout of :meth:`spin_until` [s].
    spin_timeout = 5.0
    #: Longest wait of one ``spin_once`` in :meth:`spin_until` [s].
    spin_step = 0.01
    #: QoS depth of the io node's publishers and subscriptions (the loop topics' depth).
    depth = 10

    def __init__(self, *args: Any, io_name: str | None = None, namespace: str = '/',
                 **kwargs: Any) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.namespace = namespace
        self.nodes: list[Node] = []
        self._clients: dict[tuple[type, str], Client] = {}
        self._closed = False
        try:
            self.executor = SingleThreadedExecutor(context=self.context)
            self.io = rclpy.create_node(io_name or self.io_name, context=self.context,
                                        namespace=namespace)
            self.executor.add_node(self.io)
            self.setup(*args, **kwargs)
        except BaseException:
            self.close()
            raise

    def setup(self) -> None:
        """Create the nodes under test and the io endpoints; wait until they are matched.

        Override in a subclass (any signature); the base class creates nothing.
        """

    # --- composition -----------------------------------------------------------------------------
    def add(self, node_class: Callable[..., Node], **kwargs: Any) -> Node:
        """Create ``node_class(context=<the harness context>, **kwargs)``, spin it, return it.

        Args:
            node_class: a node class (or factory) taking ``context=`` and ``**kwargs``, e.g.
                ``parameter_overrides=``.
            **kwargs: further constructor arguments; ``namespace=`` defaults to the harness's
                when it is not ``/``.
        """
        if self.namespace != '/':
            kwargs.setdefault('namespace', self.namespace)
        node = node_class(context=self.context, **kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def publisher(self, msg_type: type, topic: str) -> Publisher:
        """A publisher of the io node on ``topic`` (reliable, depth :attr:`depth`)."""
        return self.io.create_publisher(msg_type, topic, self.depth)

    def record(
        self, msg_type: type, topic: str, callback: Callable[[Any], None] | None = None
    ) -> Received:
        """Subscribe the io node to ``topic``; returns the list that every message is appended to.

        Args:
            msg_type: the message type.
            topic: the topic name.
            callback: called with each message after it was appended (e.g. to answer it).
        """
        received = Received()

        def on_message(msg: Any) -> None:
            received.append(msg)
            if callback is not None:
                callback(msg)

        received.subscription = self.io.create_subscription(
            msg_type, topic, on_message, self.depth)
        return received

    # --- matching --------------------------------------------------------------------------------
    @staticmethod
    def matched(*endpoints: Publisher | Subscription | Received) -> bool:
        """True when every publisher has a subscription and every subscription a publisher.

        Args:
            *endpoints: publishers (of any node), subscriptions, or lists from :meth:`record`.
        """
        for endpoint in endpoints:
            if isinstance(endpoint, Received):
                endpoint = endpoint.subscription
            if isinstance(endpoint, Publisher):
                if not endpoint.get_subscription_count():
                    return False
            elif not endpoint.get_publisher_count():
                return False
        return True

    def wait_for_matched(
        self, *endpoints: Publisher | Subscription | Received, timeout: float | None = None
    ) -> None:
        """Spin until :meth:`matched` holds for ``endpoints`` (see :meth:`spin_until`)."""
        self.spin_until(lambda: self.matched(*endpoints), timeout=timeout,
                        message='endpoints not matched')

    # --- spinning --------------------------------------------------------------------------------
    def spin_until(
        self,
        cond: Callable[[], Any],
        timeout: float | None = None,
        message: str | Callable[[], str] = 'timeout',
        process: RosProcess | None = None,
    ) -> None:
        """Spin the executor until ``cond()`` is true.

        Args:
            cond: the condition, checked before each ``spin_once``.
            timeout: wall-clock limit [s] (default: the class attribute ``spin_timeout``).
            message: the ``AssertionError`` message on timeout, or a callable that makes it then
                (e.g. ``lambda: f'{len(received)} received'``).
            process: fail at once, with its output, when this process has ended meanwhile.

        Raises:
            AssertionError: on timeout, or when ``process`` ended.
        """
        end = time.monotonic() + (self.spin_timeout if timeout is None else timeout)
        while not cond():
            if process is not None:
                process.assert_running()
            if time.monotonic() >= end:
                raise AssertionError(message() if callable(message) else message)
            self.executor.spin_once(timeout_sec=self.spin_step)

    def spin_for(self, seconds: float, step: float = 0.005) -> None:
        """Spin the executor for ``seconds`` of wall-clock time, ``step`` [s] at most per wait."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=step)

    def call(self, srv_type: type, name: str, request: Any, timeout: float = 5.0) -> Any:
        """Call service ``name`` from the io node, spinning until the reply; returns it.

        Raises:
            AssertionError: when the service is not available, or does not reply, within
                ``timeout`` [s].
        """
        client = self._clients.get((srv_type, name))
        if client is None:
            client = self._clients[(srv_type, name)] = self.io.create_client(srv_type, name)
        self.spin_until(client.service_is_ready, timeout=timeout,
                        message=f'service {name} not available after {timeout} s')
        future = client.call_async(request)
        self.spin_until(future.done, timeout=timeout,
                        message=f'service {name} did not reply within {timeout} s')
        return future.result()

    # --- teardown --------------------------------------------------------------------------------
    def close(self) -> None:
        """Shut the executor down, destroy every node, shut the context down (idempotent)."""
        if self._closed:
            return
        self._closed = True
        executor = getattr(self, 'executor', None)
        if executor is not None:
            executor.shutdown()
        for node in self.nodes + ([self.io] if hasattr(self, 'io') else []):
            node.destroy_node()
        self.nodes = []
        rclpy.shutdown(context=self.context)

    def __enter__(self) -> NodeHarness:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def installed(
    package: str,
    executable: str,
    *share_files: str,
    on_missing: Callable[[str], Any] | None = None,
) -> tuple[Path, ...]:
    """Paths of an installed executable and of files in its package's share folder.

    Looks the package up through the ament index, as ``ros2 run`` does.

    Args:
        package: the package name.
        executable: the executable in ``<prefix>/lib/<package>/``.
        *share_files: paths relative to ``<prefix>/share/<package>/`` (e.g. ``config/x.yaml``).
        on_missing: called with a message when the package is not installed (``pytest.skip`` or
            ``pytest.fail``); by default ``PackageNotFoundError`` propagates.

    Returns:
        ``(executable_path, *share_file_paths)``.

    Raises:
        AssertionError: the package is installed but the executable or a file is missing.
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError:
        if on_missing is None:
            raise
        on_missing(f'{package} is not installed (run through `make test`)')
        raise
    exe = prefix / 'lib' / package / executable
    if not (exe.is_file() and os.access(exe, os.X_OK)):
        raise AssertionError(f'{exe} missing or not executable')
    files = [prefix / 'share' / package / name for name in share_files]
    for path in files:
        if not path.is_file():
            raise AssertionError(f'{path} missing')
    return (exe, *files)


class RosProcess:
    """A program in its own process, with ROS arguments, output captured; stopped with a signal.

    Started at construction as ``argv... --ros-args [--params-file params_file] [ros_args...]``
    (``--ros-args`` only when there are ROS arguments), with stdout and stderr together in one
    pipe that :meth:`stop` reads (so the process should not log more than a pipe holds, ~64 KiB,
    before it is stopped: it would block on its output). As a context manager, leaving the block
    stops the process if it still runs (SIGINT, then SIGKILL) and reports nothing; call
    :meth:`stop` to check the exit.

    Args:
        argv: the program and its own arguments (``exe``, ``[exe]``,
            ``[sys.executable, '-c', code]``).
        params_file: a ROS 2 params file (``--params-file``).
        ros_args: further ROS arguments, e.g. ``['-r', '__node:=name', '-p', 'a:=1']``.
        env: the environment (default: this process's).

    Attributes:
        popen: the ``subprocess.Popen``.
        name: the program's file name (for messages).
        output: what the process wrote, once :meth:`stop` (or a failed :meth:`assert_running`) has
            read it.
    """

    def __init__(
        self,
        argv: Iterable[str | Path] | str | Path,
        params_file: str | Path | None = None,
        ros_args: Iterable[str] = (),
        env: dict[str, str] | None = None,
    ) -> None:
        cmd = [str(argv)] if isinstance(argv, (str, Path)) else [str(a) for a in argv]
        extra = (['--params-file', str(params_file)] if params_file is not None else [])
        extra += [str(a) for a in ros_args]
        if extra:
            cmd += ['--ros-args', *extra]
        self.cmd = cmd
        self.name = Path(cmd[0]).name
        self.output = ''
        self.popen = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      text=True, env=env)

    def assert_running(self) -> None:
        """Raise ``AssertionError`` with the process's output when it has exited."""
        if self.popen.poll() is not None:
            self.output += self.popen.communicate()[0] or ''
            raise AssertionError(
                f'{self.name} exited with {self.popen.returncode}:\n{self.output}')

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        """Send ``sig`` (if the process still runs), wait for its exit, return its exit code.

        Raises:
            AssertionError: the process did not exit within ``timeout`` [s]; it is killed then and
                its output is in the message.
        """
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
        try:
            self.output += self.popen.communicate(timeout=timeout)[0] or ''
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.output += self.popen.communicate()[0] or ''
            raise AssertionError(f'{self.name} did not stop on {signal.Signals(sig).name} '
                                 f'within {timeout} s:\n{self.output}') from None
        return self.popen.returncode

    def __enter__(self) -> RosProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.popen.returncode is None:
            try:
                self.stop()
            except AssertionError:
                pass  # killed; the block's own outcome is what the test reports
