"""A node's parameter declaration on rclpy: declare, validate on set, apply at the next sample.

:class:`NodeParameters` declares every spec of a :class:`haptic_common.params.NodeParams` on a
node (``ParameterDescriptor`` with the description and unit, the range where rclpy can hold it,
``read_only``, dynamic typing), reads the start values, and from then on:

1. validates each change when it is set: the spec's check (type, length, bounds, choices), then
   the node's own ``check`` of the whole candidate set (its core's rules); a refusal is
   ``SetParametersResult(successful=False, reason=...)`` with what is allowed, and the parameter
   keeps its value;
2. keeps accepted values pending (a change is committed only once every on-set callback of the
   node has accepted it, in the post-set callback);
3. hands them over when the node calls :meth:`NodeParameters.take` at the top of its sample
   callback: the core never sees a value in the middle of a sample.

Parameters named in ``immediate`` are handed to ``on_immediate`` as soon as they are set (and are
applied values from then on): the period of a timer, which is not sample data, or the changes of
a core that itself holds them until its next step (the device simulator).

Usage::

    self.params = NodeParameters(self, GUARD, check=self._check)
    ...
    def _on_sample(self, msg):
        update = self.params.take()
        if update is not None:
            self.core.set_params(**update.changes)
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from haptic_common.params import (
    BOOL,
    DOUBLE,
    DOUBLE_ARRAY,
    INTEGER,
    INTEGER_ARRAY,
    STRING,
    STRING_ARRAY,
    NodeParams,
    ParameterError,
    ParamSpec,
    plain,
)
from haptic_common.ros_util import descriptor

__all__ = ['NodeParameters', 'Update', 'ros_descriptor']

_UNSET_TYPES = {
    BOOL: Parameter.Type.BOOL, INTEGER: Parameter.Type.INTEGER, DOUBLE: Parameter.Type.DOUBLE,
    STRING: Parameter.Type.STRING, INTEGER_ARRAY: Parameter.Type.INTEGER_ARRAY,
    DOUBLE_ARRAY: Parameter.Type.DOUBLE_ARRAY, STRING_ARRAY: Parameter.Type.STRING_ARRAY,
}


def ros_descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of ``spec``: description with unit, range, read-only, typing.

    A range goes into the descriptor (where rclpy refuses a value outside it) when the spec has
    both bounds, both inclusive, on a static scalar; other bounds are checked by the spec.
    """
    both = (spec.minimum is not None and spec.maximum is not None
            and not spec.min_exclusive and not spec.max_exclusive and not spec.dynamic)
    float_range = int_range = None
    if both and spec.type == DOUBLE:
        float_range = (spec.minimum, spec.maximum)
    elif both and spec.type == INTEGER:
        int_range = (int(spec.minimum), int(spec.maximum))
    constraints = ' | '.join(spec.choices) if spec.choices else spec.constraint
    d = descriptor(spec.text(), read_only=spec.read_only, float_range=float_range,
                   int_range=int_range, additional_constraints=constraints)
    d.dynamic_typing = spec.dynamic
    return d


@dataclass
class Update:
    """Changes accepted since the last sample, handed over by :meth:`NodeParameters.take`.

    Attributes:
        changes: name -> new value of every parameter changed (the newest value of each).
        values: every value after the changes.
        previous: every value before them.
        checked: what the node's ``check`` returned for ``values`` (e.g. its core's validated
            parameter object), or None.
    """

    changes: dict[str, Any]
    values: dict[str, Any]
    previous: dict[str, Any]
    checked: Any = None

    def given(self, *names: str) -> bool:
        """True when one of ``names`` was set (to a new value or to the one it had)."""
        return any(n in self.changes for n in names)

    def changed(self, *names: str) -> bool:
        """True when one of ``names`` has a value other than before."""
        return any(self.values[n] != self.previous[n] for n in names if n in self.changes)


@dataclass
class _Proposal:
    values: dict[str, Any]
    changes: dict[str, Any]
    checked: Any = None
    immediate: dict[str, Any] = field(default_factory=dict)


class NodeParameters:
    """The declared parameters of one node (module docstring).

    Args:
        node: the node; its name is used in log lines.
        declaration: the node's specs.
        check: ``check(values, changes)`` of a candidate set (every value, with ``changes``
            applied); raises ``ValueError`` or ``TypeError`` with what is allowed to refuse it;
            its return value is handed over as :attr:`Update.checked`. Called at start too, with
            ``changes`` = every value.
        immediate: names handed to ``on_immediate`` when set instead of at the next sample.
        on_immediate: ``on_immediate(changes)`` for the ``immediate`` names.
        defaults: declared defaults that replace the spec's where they depend on the start
            (the URDF in use, the start time); the spec's default documents them.

    Raises:
        ParameterError: a start value (an override, a params file) refused by its spec.
        ValueError, TypeError: a start value set refused by ``check``.
    """

    def __init__(
        self,
        node: Node,
        declaration: NodeParams,
        *,
        check: Callable[[dict[str, Any], dict[str, Any]], Any] | None = None,
        immediate: Iterable[str] = (),
        on_immediate: Callable[[dict[str, Any]], None] | None = None,
        defaults: Mapping[str, Any] | None = None,
    ) -> None:
        self.node = node
        self.declaration = declaration
        self._check = check
        self.immediate = frozenset(immediate)
        self._on_immediate = on_immediate
        defaults = dict(defaults or {})
        unknown = sorted(set(defaults) - set(declaration.names()))
        if unknown:
            raise KeyError(f'{declaration.node}: defaults for undeclared parameters {unknown}')
        for spec in declaration:
            default = defaults.get(spec.name, spec.default)
            if default is None:
                default = _UNSET_TYPES[spec.type]
            node.declare_parameter(spec.name, default, ros_descriptor(spec))
        values = {}
        for spec in declaration:
            try:
                value = plain(node.get_parameter(spec.name).value)
            except ParameterUninitializedException:
                value = None
            if spec.check(value):
                raise ParameterError(spec.name, value, spec.allowed())
            values[spec.name] = value
        self.values: dict[str, Any] = values
        self.checked = check(dict(values), dict(values)) if check is not None else None
        self._pending: Update | None = None
        self._proposal: _Proposal | None = None
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._after_set)

    def __getitem__(self, name: str) -> Any:
        """The applied value of ``name``."""
        return self.values[name]

    @property
    def pending(self) -> bool:
        """True when accepted changes wait for the next sample."""
        return self._pending is not None

    def take(self) -> Update | None:
        """The changes accepted since the last call, now applied; None when there are none.

        Call it at the top of the sample callback, before the core computes the sample.
        """
        update, self._pending = self._pending, None
        if update is not None:
            self.values = update.values
        return update

    # --- callbacks --------------------------------------------------------------------------
    def _refuse(self, reason: str) -> SetParametersResult:
        self._proposal = None
        self.node.get_logger().warning(f'parameter change refused: {reason}')
        return SetParametersResult(successful=False, reason=reason)

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        self._proposal = None
        changes: dict[str, Any] = {}
        for p in parameters:
            if p.name not in self.declaration:
                continue  # use_sim_time and the other parameters every node has
            value = plain(p.value)
            reason = self.declaration[p.name].check(value)
            if reason:
                return self._refuse(reason)
            changes[p.name] = value
        if not changes:
            return SetParametersResult(successful=True)
        base = self._pending.values if self._pending is not None else self.values
        candidate = {**base, **changes}
        checked = None
        if self._check is not None:
            try:
                checked = self._check(dict(candidate), dict(changes))
            except (ValueError, TypeError) as exc:
                return self._refuse(str(exc))
        immediate = {k: v for k, v in changes.items() if k in self.immediate}
        self._proposal = _Proposal(candidate, changes, checked, immediate)
        return SetParametersResult(successful=True)

    def _after_set(self, parameters: list[Parameter]) -> None:  # noqa: ARG002
        proposal, self._proposal = self._proposal, None
        if proposal is None:
            return
        immediate = proposal.immediate
        if immediate:
            self.values = {**self.values, **immediate}
            if self._pending is not None:
                self._pending.values = {**self._pending.values, **immediate}
        later = {k: v for k, v in proposal.changes.items() if k not in immediate}
        if later:
            if self._pending is None:
                self._pending = Update({}, proposal.values, dict(self.values), proposal.checked)
            self._pending.changes.update(later)
            self._pending.values = proposal.values
            self._pending.checked = proposal.checked
        if immediate and self._on_immediate is not None:
            self._on_immediate(immediate)

    # --- helpers ----------------------------------------------------------------------------
    def current(self) -> Mapping[str, Any]:
        """The newest accepted values (the pending ones when there are, else the applied)."""
        return self._pending.values if self._pending is not None else self.values
