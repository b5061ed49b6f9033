"""Readiness of a graph of processes: every node's ``~/ready`` service and the caller's wait.

DDS matches endpoints pairwise and each side on its own: a publisher may already see a
subscription that does not see it yet, and a sample published then is lost for that reader. Only
the node that owns an endpoint knows what the endpoint has matched, so every loop node answers
``~/ready`` (``haptic_msgs/srv/Ready``) about itself. Given the graph the caller expects (per
topic, how many publishers and subscriptions it holds), it is ready when each of its
subscriptions is matched with at least the topic's publishers and each of its publishers with at
least the topic's subscriptions; the answer lists what is not matched yet and the node's own
endpoints.

A caller (``haptic_experiment run --processes``, the fault suites, ``haptic_ctl start``) uses
:func:`wait_until_ready`: it asks every node for its endpoints, builds the expected graph from the
answers (plus its own node's endpoints and any topic counts it requires), asks again with that
graph until every node answers ready for the graph of the same answers, and only then starts the
device. On timeout the error names every node that is not ready and what it waits for.

Usage in a node (one line in ``__init__``)::

    add_ready_service(self)                      # or add_ready_service(self, extra=self._check)

``extra(expected) -> list[str]`` adds a node's own conditions (lines of what it waits for).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

from rclpy.node import Node

__all__ = ['READY_SERVICE', 'IGNORED_TOPICS', 'ReadinessError', 'NodeAnswer', 'add_ready_service',
           'endpoints', 'expected_graph', 'waiting_for', 'wait_until_ready']

READY_SERVICE = '~/ready'
# Topics every node has, which no node of the loop needs matched (as in lockstep graphs).
IGNORED_TOPICS = frozenset({'/rosout', '/parameter_events'})
# Wall time between two rounds of questions [s] and the wait for one round's answers [s].
POLL_PERIOD_S = 0.05
ANSWER_TIMEOUT_S = 5.0

# topic -> (publishers, subscriptions) the graph holds
Graph = dict[str, tuple[int, int]]


class ReadinessError(RuntimeError):
    """The graph was not ready in time; the message names every node that was not and why."""


@dataclass
class NodeAnswer:
    """One node's answer to ``~/ready``."""

    ready: bool
    waiting: list[str]
    published: list[str]
    subscribed: list[str]


def endpoints(node: Node) -> tuple[list[str], list[str]]:
    """(published, subscribed) topics of ``node``: one entry per endpoint, ignored topics out."""
    published = [p.topic_name for p in node.publishers if p.topic_name not in IGNORED_TOPICS]
    subscribed = [s.topic_name for s in node.subscriptions if s.topic_name not in IGNORED_TOPICS]
    return published, subscribed


def waiting_for(node: Node, expected: Mapping[str, tuple[int, int]]) -> list[str]:
    """What ``node``'s endpoints have not matched yet of the ``expected`` graph (one line each)."""
    lines = []
    for pub in node.publishers:
        topic = pub.topic_name
        need = expected.get(topic, (0, 0))[1]
        if topic not in IGNORED_TOPICS and need and pub.get_subscription_count() < need:
            lines.append(f'publisher {topic}: {pub.get_subscription_count()}/{need} '
                         'subscriptions')
    for sub in node.subscriptions:
        topic = sub.topic_name
        need = expected.get(topic, (0, 0))[0]
        if topic not in IGNORED_TOPICS and need and sub.get_publisher_count() < need:
            lines.append(f'subscription {topic}: {sub.get_publisher_count()}/{need} publishers')
    return lines


def add_ready_service(node: Node, extra: Callable[[Graph], list[str]] | None = None):
    """Give ``node`` its ``~/ready`` service (``haptic_msgs/srv/Ready``); returns the service."""
    from haptic_msgs.srv import Ready

    def answer(request, response):
        expected = {t: (int(p), int(s)) for t, p, s in zip(
            request.topics, request.publishers, request.subscriptions, strict=False)}
        lines = waiting_for(node, expected)
        if extra is not None:
            lines += list(extra(expected))
        response.published, response.subscribed = endpoints(node)
        response.waiting = lines
        response.ready = not lines
        return response

    return node.create_service(Ready, READY_SERVICE, answer)


def expected_graph(answers: Iterable[tuple[Sequence[str], Sequence[str]]],
                   require: Mapping[str, tuple[int, int]] | None = None) -> Graph:
    """The graph of the nodes' (published, subscribed) lists, at least ``require`` per topic."""
    pubs, subs = Counter(), Counter()
    for published, subscribed in answers:
        pubs.update(published)
        subs.update(subscribed)
    graph = {t: (pubs[t], subs[t]) for t in sorted(set(pubs) | set(subs))}
    for topic, (p, s) in (require or {}).items():
        have = graph.get(topic, (0, 0))
        graph[topic] = (max(have[0], int(p)), max(have[1], int(s)))
    return graph


def wait_until_ready(node: Node, nodes: Sequence[str], spin_once: Callable[[float], None],
                     timeout: float, require: Mapping[str, tuple[int, int]] | None = None,
                     check: Callable[[], None] | None = None) -> dict:
    """Wait until every node of ``nodes`` answers ``~/ready`` for the graph of their answers.

    Names of ``nodes`` are relative to ``node``'s namespace, or absolute. The graph is that of the
    nodes' answers and of ``node``'s own endpoints: the caller's node takes part, its endpoints
    must be matched too.
    ``spin_once(timeout_sec)`` spins ``node``; ``check()`` is called at every round (e.g. to raise
    when a process died). ``require`` adds topic counts the graph must have at least.

    Returns:
        ``{'rounds', 'wall_s', 'graph'}`` of the round that found every node ready.

    Raises:
        ReadinessError: after ``timeout`` wall seconds, naming each node not ready and why.
    """
    from haptic_msgs.srv import Ready

    t0 = time.monotonic()
    deadline = t0 + timeout
    clients = {name: node.create_client(Ready, f'{name.rstrip("/")}/ready') for name in nodes}
    graph: Graph = {}
    status: dict[str, list[str]] = {name: ['no ~/ready service found'] for name in nodes}
    rounds = 0
    try:
        while True:
            if check is not None:
                check()
            missing = [n for n, c in clients.items() if not c.service_is_ready()]
            for name in missing:
                status[name] = ['no ~/ready service found']
            if not missing:
                rounds += 1
                request = Ready.Request()
                request.topics = list(graph)
                request.publishers = [graph[t][0] for t in graph]
                request.subscriptions = [graph[t][1] for t in graph]
                futures = {n: c.call_async(request) for n, c in clients.items()}
                answer_deadline = time.monotonic() + ANSWER_TIMEOUT_S  # a round is completed
                while (not all(f.done() for f in futures.values())
                       and time.monotonic() < answer_deadline):
                    spin_once(POLL_PERIOD_S)
                answers = {}
                for name, future in futures.items():
                    if future.done() and future.exception() is None:
                        r = future.result()
                        answers[name] = NodeAnswer(bool(r.ready), list(r.waiting),
                                                   list(r.published), list(r.subscribed))
                        status[name] = answers[name].waiting
                    else:
                        future.cancel()
                        status[name] = ['no answer to ~/ready']
                own = endpoints(node)
                new_graph = expected_graph(
                    [own, *((a.published, a.subscribed) for a in answers.values())], require)
                own_waiting = waiting_for(node, graph)
                status[node.get_fully_qualified_name()] = own_waiting
                if (len(answers) == len(clients) and all(a.ready for a in answers.values())
                        and not own_waiting and new_graph == graph):
                    return {'rounds': rounds, 'wall_s': time.monotonic() - t0, 'graph': graph}
                graph = new_graph
            if time.monotonic() > deadline:
                why = '; '.join(f'{name}: {", ".join(lines)}'
                                for name, lines in status.items() if lines)
                raise ReadinessError(f'graph not ready after {timeout:g} s: '
                                     + (why or 'the nodes\' endpoints still changing'))
            end = time.monotonic() + POLL_PERIOD_S
            while time.monotonic() < end:
                spin_once(POLL_PERIOD_S)
    finally:
        for client in clients.values():
            node.destroy_client(client)
