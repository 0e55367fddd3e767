"""Parameters as an interface: each declared with a description, a range and a validation rule.

A node lists its parameters as :class:`ParamSpec` s and calls :func:`declare_parameters`; it gets a
:class:`ParamStore`, a live read-only mapping of the current values. An invalid value set at run time
(out of range, not a choice, failing ``validate``, wrong type, read-only) is rejected with a reason
and the store, and so the node's behaviour, is unchanged.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from gaze_nav.executables import NODE_EXECUTABLES

Validator = Callable[[Any], "str | None"]


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    ``minimum``/``maximum`` bound a number (or every element of a number list); ``step`` (integers
    only) sets the IntegerRange step; ``choices`` restricts a string; ``validate`` returns an error
    string for an invalid value or None.
    """

    name: str
    default: Any
    description: str
    minimum: float | None = None
    maximum: float | None = None
    step: int | None = None
    choices: Sequence[str] | None = None
    read_only: bool = False
    validate: Validator | None = None

    def descriptor(self) -> ParameterDescriptor:
        """The ROS descriptor: description, range (scalars only; lists are checked in :meth:`check`)."""
        text = self.description
        if self.choices:
            text += f" One of: {', '.join(self.choices)}."
        descriptor = ParameterDescriptor(name=self.name, description=text, read_only=self.read_only)
        if isinstance(self.default, bool) or self.minimum is None and self.maximum is None:
            return descriptor
        if isinstance(self.default, int):
            descriptor.integer_range = [IntegerRange(
                from_value=int(self.minimum if self.minimum is not None else -(2**62)),
                to_value=int(self.maximum if self.maximum is not None else 2**62),
                step=int(self.step or 0),
            )]
        elif isinstance(self.default, float):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.minimum if self.minimum is not None else -math.inf),
                to_value=float(self.maximum if self.maximum is not None else math.inf),
                step=0.0,
            )]
        else:
            descriptor.additional_constraints = (
                f"each element in [{self.minimum}, {self.maximum}]"
            )
        return descriptor

    def check(self, value: Any) -> str | None:
        """Reason why ``value`` is invalid for this parameter, or None."""
        numbers: list[Any] = []
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            numbers = [value]
        elif isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
            numbers = [v for v in list(value) if isinstance(v, (int, float)) and not isinstance(v, bool)]
        for number in numbers:
            if isinstance(number, float) and not math.isfinite(number):
                return f"{self.name}: {number} is not finite"
            if self.minimum is not None and number < self.minimum:
                return f"{self.name}: {number} is below the minimum {self.minimum}"
            if self.maximum is not None and number > self.maximum:
                return f"{self.name}: {number} is above the maximum {self.maximum}"
        if self.step and isinstance(value, int) and self.minimum is not None:
            if (value - int(self.minimum)) % self.step:
                return f"{self.name}: {value} is not {self.minimum} + a multiple of {self.step}"
        if self.choices is not None and value not in self.choices:
            return f"{self.name}: {value!r} is not one of {', '.join(self.choices)}"
        if self.validate is not None:
            return self.validate(value)
        return None


def node_parameters(node: str) -> tuple[ParamSpec, ...]:
    """The parameters node ``node`` (a :data:`gaze_nav.executables.NODE_EXECUTABLES` name) declares.

    Raises:
        KeyError: for a name that is not one of the package's nodes.
    """
    return tuple(importlib.import_module(NODE_EXECUTABLES[node].split(":")[0]).PARAMETERS)


def node_values(node: str, config: str | Path, overrides: Mapping[str, Mapping[str, Any]] | None = None
                ) -> dict[str, Any]:
    """Node ``node``'s parameter values as a run sets them: its declared defaults, then the parameters file
    ``config``'s (``/**``, then the node's own section), then ``overrides`` (``{node: {name: value}}``)."""
    with open(config, encoding="utf-8") as stream:
        document = yaml.safe_load(stream) or {}
    values = {spec.name: spec.default for spec in node_parameters(node)}
    for section in ("/**", node):
        values.update((document.get(section) or {}).get("ros__parameters") or {})
    values.update((overrides or {}).get(node, {}))
    return values


def checked_value(spec: ParamSpec, value: Any) -> Any:
    """``value`` as parameter ``spec`` takes it: an integer (or a list of them) where the declaration is a
    float becomes a float, as a YAML parameters file's ``0`` would have to be written ``0.0`` for ROS.

    Raises:
        ValueError: naming the parameter, for a value of another type than the declaration's or one
            :meth:`ParamSpec.check` rejects.
    """
    default = spec.default
    if isinstance(value, int) and not isinstance(value, bool) and isinstance(default, float):
        value = float(value)
    elif isinstance(value, list) and isinstance(default, (list, tuple)) and default and all(
            isinstance(v, float) for v in default):
        value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
    kind = list if isinstance(default, (list, tuple)) else type(default)
    if not isinstance(value, kind) or isinstance(value, bool) != isinstance(default, bool):
        raise ValueError(f"{spec.name}: expected a value of type {kind.__name__} (default {default!r}), got {value!r}")
    reason = spec.check(value)
    if reason is not None:
        raise ValueError(reason if reason.startswith(spec.name) else f"{spec.name}: {reason}")
    return value


def check_name(value: Any) -> str | None:
    """A ``validate`` for frame and topic names: non-empty and without whitespace.

    An empty frame name would silently match messages that carry no frame at all.
    """
    if not isinstance(value, str) or not value or any(c.isspace() for c in value):
        return f"expected a non-empty name without spaces, got {value!r}"
    return None


#: Frame names and topic names follow the same rule.
check_frame_name = check_name


def check_limit_pair(value: Any) -> str | None:
    """A ``validate`` for joint limits ``[lower, upper]`` with lower < upper."""
    if len(value) != 2 or not value[0] < value[1]:
        return f"expected [lower, upper] with lower < upper, got {list(value)}"
    return None


class ParamStore(Mapping[str, Any]):
    """Live, read-only view of a node's current parameter values."""

    def __init__(self, values: dict[str, Any]) -> None:
        self._values = values
        self._callbacks: list[Callable[[dict[str, Any]], None]] = []

    def __getitem__(self, name: str) -> Any:
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def on_change(self, callback: Callable[[dict[str, Any]], None]) -> None:
        """Call ``callback(changed: dict name -> new value)`` after each accepted change."""
        self._callbacks.append(callback)

    def _apply(self, changed: dict[str, Any]) -> None:
        self._values.update(changed)
        for callback in self._callbacks:
            callback(dict(changed))


def _plain(value: Any) -> Any:
    """Parameter values as plain Python (arrays from rclpy become lists)."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    return value


def declare_parameters(
    node: Node,
    specs: Sequence[ParamSpec],
    check_all: Callable[[dict[str, Any]], str | None] | None = None,
) -> ParamStore:
    """Declare ``specs`` on ``node`` and return the live store of their values.

    ``check_all`` validates the combination (the would-be values after a change) and returns a reason
    to reject it, or None. Initial values (from a params file or overrides) are checked too: an
    invalid one raises ``ValueError`` at start-up, naming the parameter.
    """
    by_name = {spec.name: spec for spec in specs}
    values: dict[str, Any] = {}
    for spec in specs:
        value = _plain(node.declare_parameter(spec.name, spec.default, spec.descriptor()).value)
        reason = spec.check(value)
        if reason:
            raise ValueError(f"invalid parameter {reason}")
        values[spec.name] = value
    if check_all is not None:
        reason = check_all(dict(values))
        if reason:
            raise ValueError(f"invalid parameters: {reason}")
    store = ParamStore(values)

    def on_set(parameters: list[Parameter]) -> SetParametersResult:
        proposed = dict(store)
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            if spec is None:
                continue
            value = _plain(parameter.value)
            if type(value) is not type(spec.default) and not (
                isinstance(spec.default, float) and isinstance(value, int) and not isinstance(value, bool)
            ):
                return SetParametersResult(
                    successful=False,
                    reason=f"{parameter.name}: expected {type(spec.default).__name__}, got {type(value).__name__}",
                )
            reason = spec.check(value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            proposed[parameter.name] = value
        if check_all is not None:
            reason = check_all(proposed)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def post_set(parameters: list[Parameter]) -> None:
        changed = {p.name: _plain(p.value) for p in parameters if p.name in by_name}
        if changed:
            store._apply(changed)

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)
    return store
