"""Graphs that hear no other: private discovery for in-process graphs, a domain per process graph.

Two graphs that share a ROS domain and a discovery range hear each other: a second experiment, a
test run or a lab graph on the same machine then feeds its messages into this one (lockstep
results silently change; in realtime one workstation's controller could command another's
motors). This module keeps every graph the project starts apart:

* :func:`isolated_context`: an rclpy context whose automatic discovery is ``OFF``. Nodes of one
  context share one DDS participant and match each other; no other participant is discovered, on
  this machine or elsewhere, whatever its domain. This is what in-process graphs use (the
  experiments' lockstep runs, the tests' private contexts, sweep workers).
* :func:`reserve_domain`: a ROS domain id no other process of this machine holds, for a graph of
  several processes (``haptic_experiment --processes``, a test session). Ids are leased with an
  exclusive ``flock`` on a file per id in :data:`LOCK_DIR`, released when the lease is closed or
  its process ends, so concurrent runs never draw the same id. Only ids 1..101 are leased: 0 is
  the default domain of lab graphs, and on Linux ids above 101 put DDS ports into the ephemeral
  range.
* :func:`process_environ`: the environment for the processes of such a graph (its domain, and
  localhost discovery unless the caller's environment asks for another range).

Usage::

    with isolated_context() as ctx:            # in-process graph: nothing else is heard
        nodes = [DeviceNode(context=ctx), ...]

    with reserve_domain() as lease:            # a graph of processes
        env = process_environ(lease.domain_id)
        subprocess.Popen([...], env=env)
        with isolated_context(domain_id=lease.domain_id, discovery='LOCALHOST') as ctx:
            ...                                # this process's node joins that graph
"""

from __future__ import annotations

import fcntl
import os
import random
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

import rclpy
from rclpy.context import Context

__all__ = [
    'DISCOVERY_RANGES',
    'DomainLease',
    'IsolationError',
    'LOCK_DIR',
    'init_context',
    'isolated_context',
    'process_environ',
    'reserve_domain',
]

DISCOVERY_ENV = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
DOMAIN_ENV = 'ROS_DOMAIN_ID'
#: Values of ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (REP 2009 / ROS 2 Jazzy).
DISCOVERY_RANGES = ('OFF', 'LOCALHOST', 'SUBNET', 'SYSTEM_DEFAULT')
#: Domain ids this module leases (see the module docstring).
LEASED_DOMAINS = range(1, 102)
#: Where the lease files live (``HAPTIC_DOMAIN_LOCK_DIR`` overrides it).
LOCK_DIR = Path(os.environ.get('HAPTIC_DOMAIN_LOCK_DIR')
                or Path(tempfile.gettempdir()) / 'haptic_ros_domains')


class IsolationError(RuntimeError):
    """No domain could be leased, or a discovery range is not one ROS 2 knows."""


class DomainLease:
    """An exclusive lease of one ROS domain id on this machine; a context manager.

    Attributes:
        domain_id: the leased id.
    """

    def __init__(self, domain_id: int, fd: int) -> None:
        self.domain_id = domain_id
        self._fd: int | None = fd

    def close(self) -> None:
        """Release the id (also done by the OS when the process ends)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f'DomainLease(domain_id={self.domain_id})'


def reserve_domain(lock_dir: Path | None = None) -> DomainLease:
    """Lease a domain id that no other process on this machine holds through this function.

    The ids are tried in a random order (so that leases of concurrent runs seldom contend);
    ``flock`` decides. Raises :class:`IsolationError` when all of 1..101 are held.
    """
    directory = Path(lock_dir) if lock_dir is not None else LOCK_DIR
    directory.mkdir(parents=True, exist_ok=True)
    ids = list(LEASED_DOMAINS)
    random.Random().shuffle(ids)
    for domain_id in ids:
        fd = os.open(directory / f'{domain_id}.lock', os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return DomainLease(domain_id, fd)
    raise IsolationError(
        f'every ROS domain id {LEASED_DOMAINS.start}..{LEASED_DOMAINS.stop - 1} is leased by '
        f'another process (lease files in {directory})'
    )


def _check_range(discovery: str) -> str:
    value = discovery.upper()
    if value not in DISCOVERY_RANGES:
        raise IsolationError(
            f'discovery range {discovery!r} is not one of {", ".join(DISCOVERY_RANGES)}'
        )
    return value


def init_context(domain_id: int | None = None, discovery: str = 'OFF') -> Context:
    """A new rclpy context, initialised with the given domain and discovery range.

    Args:
        domain_id: the context's ROS domain (default: ``ROS_DOMAIN_ID`` or 0, as rclpy does).
        discovery: ``OFF`` (default: the context's nodes hear each other and nothing else),
            ``LOCALHOST``, ``SUBNET`` or ``SYSTEM_DEFAULT``.

    The caller shuts it down (``rclpy.shutdown(context=...)``); :func:`isolated_context` does.
    """
    value = _check_range(discovery)
    # rcl reads the range from the environment at rclpy.init and keeps it in the context.
    previous = os.environ.get(DISCOVERY_ENV)
    os.environ[DISCOVERY_ENV] = value
    context = rclpy.Context()
    try:
        if domain_id is None:
            rclpy.init(context=context)
        else:
            rclpy.init(context=context, domain_id=int(domain_id))
    finally:
        if previous is None:
            os.environ.pop(DISCOVERY_ENV, None)
        else:
            os.environ[DISCOVERY_ENV] = previous
    return context


@contextmanager
def isolated_context(domain_id: int | None = None, discovery: str = 'OFF') -> Iterator[Context]:
    """:func:`init_context` as a context manager: the context is shut down when the block ends."""
    context = init_context(domain_id, discovery)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def process_environ(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment for the processes of a graph in ``domain_id``.

    ``ROS_DOMAIN_ID`` is set; ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is ``LOCALHOST`` unless ``base``
    (default: this process's environment) sets a valid range.
    """
    env = dict(os.environ if base is None else base)
    env[DOMAIN_ENV] = str(int(domain_id))
    current = env.get(DISCOVERY_ENV, '').upper()
    env[DISCOVERY_ENV] = current if current in DISCOVERY_RANGES and current != 'OFF' \
        else 'LOCALHOST'
    return env
