"""Every parameter of every node set to an invalid value is rejected with a reason (issue 10).

The invalid values are generated from each node's ``PARAMETERS`` (:class:`gaze_nav.ros.params.ParamSpec`):
the wrong type, ``None`` (undeclaring), below the minimum / above the maximum, NaN and inf, off the
integer step, not one of the choices, a read-only one changed, a list of the wrong length or with one
bad element, an empty or spaced frame name; plus each node's cross-checks (``check_all``). For each it
is asserted that ``set_parameters`` fails with a non-empty reason, that the parameter, the node's
parameter store and the configuration its core runs with are unchanged, and that an atomic set of a
valid and an invalid value applies neither. Finally the node's behaviour is unchanged: a valid input
after all the attempts gives exactly the output it gave before them (the probes of ``test_fuzz_nodes``).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import pytest
from rclpy.parameter import Parameter
from test_fuzz_nodes import AFTER_NS, NODE_CASES, REFERENCE_NS, FuzzHarness, digest

from gaze_nav.ros.params import ParamSpec

#: Parameters rclpy declares on every node: only the wrong type is tried on them.
BUILTIN_PARAMETERS = ("use_sim_time", "start_type_description_service")


@dataclass(frozen=True)
class NodeParams:
    """How to find a node's parameters and the configuration they produce.

    Args:
        specs: the node module's ``PARAMETERS``.
        config: node -> the configuration its core runs with (must not change on a rejected set).
        cross_checks: (name, value, words in the reason) that pass the per-parameter checks but break
            a combination rule.
        valid_change: (name, value) of one valid change (for the atomic test).
        start_up_checks: (name, value) breaking a combination rule of read-only parameters (which
            can only be given at start-up).
    """

    specs: Callable[[], Sequence[ParamSpec]]
    config: Callable[[Any], Any]
    cross_checks: Sequence[tuple[str, Any, str]] = field(default_factory=tuple)
    valid_change: tuple[str, Any] = ("", None)
    start_up_checks: Sequence[tuple[str, Any]] = field(default_factory=tuple)


def _stereo() -> NodeParams:
    from gaze_nav.nodes.stereo_node import PARAMETERS

    return NodeParams(
        specs=lambda: PARAMETERS,
        config=lambda node: (node.processor.config, node._pending_config),
        cross_checks=(("max_depth_m", 0.2, "min_depth_m"), ("min_depth_m", 7.0, "min_depth_m")),
        valid_change=("block_size", 21),
    )


def _gaze() -> NodeParams:
    from gaze_nav.nodes.gaze_node import PARAMETERS

    return NodeParams(
        specs=lambda: PARAMETERS,
        config=lambda node: node.selector.config,
        cross_checks=(("base_frame", "odom", "different frames"), ("head_frame", "base_footprint",
                                                                    "different frames")),
        valid_change=("window_s", 2.0),
    )


def _occupancy() -> NodeParams:
    from gaze_nav.nodes.occupancy_node import PARAMETERS

    return NodeParams(
        specs=lambda: PARAMETERS,
        config=lambda node: (node.grid.config, node._pending_config),
        valid_change=("p_occupied", 0.75),
        start_up_checks=(("grid_frame", "odom"), ("head_frame", "gaze_grid")),
    )


def _bridge() -> NodeParams:
    from gaze_nav.nodes.kobian_bridge import PARAMETERS

    # every parameter is read-only (they choose the driver, the rig and the topics): no valid change
    return NodeParams(specs=lambda: PARAMETERS, config=lambda node: node.config)


def _planner() -> NodeParams:
    from gaze_nav.nodes.planner_node import PARAMETERS

    return NodeParams(
        specs=lambda: PARAMETERS,
        config=lambda node: node.planner.config,
        cross_checks=(("turn_step_deg", 7.0, "360"),),
        valid_change=("cost_gain", 4.0),
    )


NODE_PARAMS: dict[str, Callable[[], NodeParams]] = {
    "stereo_node": _stereo,
    "gaze_node": _gaze,
    "occupancy_node": _occupancy,
    "kobian_bridge": _bridge,
    "planner_node": _planner,
}


# -- invalid values from a ParamSpec ------------------------------------------------------------------
def _number_outside(spec: ParamSpec, bound: float, sign: int, integer: bool) -> Any:
    """A number just beyond ``bound`` (``sign`` -1 below, +1 above)."""
    if integer:
        return int(bound) + sign * max(1, int(spec.step or 1))
    return float(bound) + sign * max(abs(float(bound)) * 0.01, 1e-3)


def _alternative(spec: ParamSpec) -> Any:
    """A value of the right type and in range that differs from the default (for read-only checks)."""
    default = spec.default
    if isinstance(default, bool):
        return not default
    if isinstance(default, int):
        candidate = default + int(spec.step or 1)
        step = int(spec.step or 1)
        return candidate if spec.maximum is None or candidate <= spec.maximum else default - step
    if isinstance(default, float):
        candidate = default * 1.01 + 0.001
        return candidate if spec.maximum is None or candidate <= spec.maximum else default * 0.99
    if isinstance(default, str):
        return spec.choices[-1] if spec.choices and spec.choices[-1] != default else default + "_other"
    if isinstance(default, list):
        return list(reversed(default)) if len(set(map(str, default))) > 1 else default + default[:1]
    raise TypeError(f"no alternative for {spec.name}")


def invalid_values(spec: ParamSpec, at_start_up: bool = False) -> list[tuple[str, Any]]:
    """(label, value) pairs that ``spec`` must reject: set at run time (a read-only one: any change) or,
    ``at_start_up``, as the initial value (a read-only one then takes any valid value)."""
    default = spec.default
    cases: list[tuple[str, Any]] = [("none", None)]
    if isinstance(default, bool):
        cases += [("type", "true"), ("type", 1), ("type", [True])]
    elif isinstance(default, int):
        cases += [("type", float(default)), ("type", str(default)), ("type", True), ("type", [default])]
    elif isinstance(default, float):
        cases += [("type", str(default)), ("type", True), ("type", [default]), ("nan", math.nan),
                  ("inf", math.inf), ("-inf", -math.inf)]
    elif isinstance(default, str):
        cases += [("type", 1), ("type", 1.0), ("type", [default]), ("type", False)]
    elif isinstance(default, list):
        element = default[0] if default else 0.0
        cases += [("type", "text"), ("type", 1.0)]
        if isinstance(element, float):
            cases += [("type", [int(v) for v in default]), ("nan element", [math.nan, *default[1:]]),
                      ("inf element", [*default[:-1], math.inf])]
        elif isinstance(element, str):
            cases += [("type", [1.0] * len(default))]
    if spec.read_only and not at_start_up:
        return [*cases, ("read-only", _alternative(spec))]
    integer = isinstance(default, int) and not isinstance(default, bool)
    if spec.minimum is not None:
        below = _number_outside(spec, spec.minimum, -1, integer)
        cases.append(("below minimum", [below, *default[1:]] if isinstance(default, list) else below))
    if spec.maximum is not None:
        above = _number_outside(spec, spec.maximum, +1, integer)
        cases.append(("above maximum", [*default[:-1], above] if isinstance(default, list) else above))
    if integer and spec.step and spec.step > 1:
        cases.append(("off step", default + 1))
    if spec.choices:
        cases += [("not a choice", "no_such_choice"), ("not a choice", "")]
        if default.upper() not in spec.choices:
            cases.append(("not a choice", default.upper()))
    if isinstance(default, list) and spec.validate is not None and len(default) == 2:
        cases += [("too short", default[:1]), ("too long", [*default, default[-1]])]
        if all(isinstance(v, float) for v in default):  # [lower, upper] limits
            cases.append(("reversed", list(reversed(default))))
    if isinstance(default, str) and spec.name.endswith("_frame"):
        cases += [("empty frame", ""), ("spaced frame", f"{default} x")]
    return cases


# -- the tests ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("node_name", sorted(NODE_PARAMS))
def test_every_invalid_parameter_value_is_rejected_with_a_reason_and_changes_nothing(
        ros: Any, node_name: str) -> None:
    params = NODE_PARAMS[node_name]()
    harness = FuzzHarness(ros, NODE_CASES[node_name]())
    node = harness.node
    reference = harness.probe(REFERENCE_NS)
    harness.deliver(harness.case.prime())

    specs = list(params.specs())
    declared = set(node.get_parameters_by_prefix(""))
    assert declared - set(BUILTIN_PARAMETERS) == {spec.name for spec in specs}, "PARAMETERS lists them all"
    store, config = dict(node.params), digest(params.config(node))
    values = {name: copy.deepcopy(node.get_parameter(name).value) for name in declared}

    attempts = [(spec.name, label, value, "") for spec in specs for label, value in invalid_values(spec)]
    attempts += [(name, "type", "yes", "") for name in BUILTIN_PARAMETERS]
    attempts += [(name, "cross-check", value, words) for name, value, words in params.cross_checks]
    rejected = 0
    for name, label, value, words in attempts:
        [result] = node.set_parameters([Parameter(name, value=value)])
        what = f"{node_name}.{name} = {value!r} ({label})"
        assert not result.successful, f"{what} was accepted"
        assert result.reason.strip(), f"{what} was rejected without a reason"
        assert words in result.reason, f"{what}: reason {result.reason!r} does not name {words!r}"
        assert node.has_parameter(name), f"{what} undeclared the parameter"
        assert dict(node.params) == store, f"{what} changed the parameter store"
        assert digest(params.config(node)) == config, f"{what} changed the node's configuration"
        current = {n: node.get_parameter(n).value for n in declared}
        assert digest(current) == digest(values), f"{what} changed a parameter value"
        rejected += 1
    print(f"{node_name}: {rejected} invalid values over {len(specs)} parameters rejected")
    assert harness.probe(AFTER_NS) == reference, "the node behaves differently after the rejected sets"


@pytest.mark.parametrize("node_name", sorted(NODE_PARAMS))
def test_an_atomic_set_with_one_invalid_value_applies_nothing_and_valid_values_still_apply(
        ros: Any, node_name: str) -> None:
    params = NODE_PARAMS[node_name]()
    node = NODE_CASES[node_name]().make(ros)
    specs = {spec.name: spec for spec in params.specs()}
    valid_name, valid_value = params.valid_change
    if not valid_name:
        assert all(spec.read_only for spec in specs.values())
        pytest.skip(f"every parameter of {node_name} is read-only: no valid change to combine")
    store, config = dict(node.params), digest(params.config(node))
    for spec in specs.values():
        if spec.name == valid_name:
            continue
        for label, value in invalid_values(spec)[1:]:  # None cannot be part of an atomic set
            result = node.set_parameters_atomically([Parameter(valid_name, value=valid_value),
                                                     Parameter(spec.name, value=value)])
            what = f"{valid_name} = {valid_value!r} with {spec.name} = {value!r} ({label})"
            assert not result.successful and result.reason.strip(), f"{what} was accepted"
            assert dict(node.params) == store and digest(params.config(node)) == config, f"{what} applied"
            assert node.get_parameter(valid_name).value == store[valid_name], f"{what} applied {valid_name}"
    # the valid change alone still applies (the rejections did not lock the node)
    assert node.set_parameters([Parameter(valid_name, value=valid_value)])[0].successful
    assert node.params[valid_name] == valid_value


def _construction_error(ros: Any, case: Any, name: str, value: Any) -> str | None:
    """The message of the error constructing the node with ``name := value`` raised (None if it started).

    Only the message is kept: the exception's traceback holds the half-built node, whose handles must be
    released now, while the test's context is alive (:func:`_release`), not by a later garbage
    collection in another test (or after the context is gone), where Fast DDS can deadlock.
    """
    try:
        return _construct(ros, case, name, value)
    finally:
        _release()


def _release() -> None:
    """Collect the node objects of a refused construction now."""
    import gc

    gc.collect()


def _construct(ros: Any, case: Any, name: str, value: Any) -> str | None:
    """:func:`_construction_error` without the collection."""
    make_kwargs: dict[str, Any] = {}
    probe_node = case.make  # the case's factory carries the node's usual overrides and driver

    class _RefusedError(Exception):
        pass

    captured: dict[str, Any] = {}

    def node_factory(node_cls: Any, name_: str | None = None, parameter_overrides: dict | None = None,
                     **kwargs: Any) -> Any:
        overrides = {**(parameter_overrides or {}), name: value}
        instance = node_cls.__new__(node_cls)
        try:
            node_cls.__init__(instance, context=ros.context,
                              parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
                              **kwargs, **make_kwargs)
        except Exception as error:  # the refusal under test
            captured["error"] = error
            try:
                instance.destroy_node()
            except Exception:  # a node that failed half-way may not be destroyable; the context cleans up
                pass
            raise _RefusedError from error
        instance.destroy_node()
        return instance

    class _Env:
        context = ros.context
        node = staticmethod(node_factory)

    try:
        probe_node(_Env())
    except _RefusedError as refused:
        refused.__cause__ = refused.__context__ = None
        error = captured.pop("error")
        message = f"{type(error).__name__}: {error}"
        error.__traceback__ = None
        return message
    return None


@pytest.mark.parametrize("node_name", sorted(NODE_PARAMS))
def test_an_invalid_initial_value_stops_the_node_at_start_up(ros: Any, node_name: str) -> None:
    """A params file or a launch override with an invalid value fails loudly instead of starting broken."""
    params = NODE_PARAMS[node_name]()
    case = NODE_CASES[node_name]()
    tried = 0
    for spec in params.specs():
        for label, value in invalid_values(spec, at_start_up=True):
            if label == "none":  # not a value a params file can give
                continue
            error = _construction_error(ros, case, spec.name, value)
            assert error is not None, f"{node_name} started with {spec.name} = {value!r} ({label})"
            assert error.split(":", 1)[1].strip(), f"{node_name} refused {spec.name} = {value!r} without a reason"
            tried += 1
    for name, value in [*((n, v) for n, v, _ in params.cross_checks), *params.start_up_checks]:
        error = _construction_error(ros, case, name, value)
        assert error is not None, f"{node_name} started with {name} = {value!r} (cross-check)"
        tried += 1
    print(f"{node_name}: {tried} invalid initial values refused")
