"""Declare the parameter table on an rclpy node and validate changes (start-up and runtime)."""

from __future__ import annotations

import math

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)

from ..core.params import PARAMETERS, PARAMETER_TABLE, ConfigError, validate
from ..core.params.schema import RENAMED


def descriptor(p) -> ParameterDescriptor:
    """Return the ParameterDescriptor of a Param: its description, choices and range."""
    text = p.description
    if p.choices:
        text += f" (one of: {', '.join(p.choices)})"
    if not p.runtime:
        text += " [fixed while running]"
    d = ParameterDescriptor(description=text)
    scalar = not isinstance(p.default, (list, str, bool))
    if (
        scalar
        and p.low is not None
        and p.high is not None
        and math.isfinite(p.low)
        and math.isfinite(p.high)
    ):
        if isinstance(p.default, int):
            d.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high), step=0)]
        else:
            d.floating_point_range = [
                FloatingPointRange(from_value=float(p.low), to_value=float(p.high), step=0.0)
            ]
    elif p.low is not None:
        d.additional_constraints = f"range [{p.low}, {p.high}]"
    return d


def declare(node, params) -> dict:
    """
    Declare each Param of `params` on `node` (--params-file / -p override their defaults).

    Returns the flat values, not yet checked. Raises ConfigError naming a parameter that rclpy
    refuses (a type or range error).
    """
    values = {}
    for p in params:
        try:
            param = node.declare_parameter(p.name, p.default, descriptor(p))
        except Exception as exc:  # rclpy raises type and range errors of its own
            raise ConfigError(f"parameter '{p.name}': {exc}") from exc
        values[p.name] = from_ros(param.value, p.default)
    return values


def declare_all(node) -> dict:
    """
    Declare every servo_node parameter (values from --params-file / -p override the defaults).

    Returns the validated flat values. Raises ConfigError naming the first bad parameter.
    """
    values = declare(node, PARAMETERS)
    # a renamed parameter given under its old name (--params-file, -p): never declared, so read
    # from the node's overrides (rclpy keeps no public view of them)
    overrides = getattr(node, "_parameter_overrides", {})
    for old, new in RENAMED.items():
        if old in overrides:
            values[old] = from_ros(overrides[old].value, PARAMETER_TABLE[new].default)
            if new not in overrides:
                del values[new]
    return validate(values)


def from_ros(value, default):
    """Convert an rclpy parameter value to the table's Python type (lists, ints for floats)."""
    if isinstance(default, list):
        return list(value) if value is not None else []
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def make_change_validator(node, get_values, is_running):
    """Make a set-parameters callback that validates a change whole and refuses it whole."""

    def on_set(params):
        proposed = dict(get_values())
        for prm in params:
            spec = PARAMETER_TABLE.get(prm.name)
            if spec is None:
                return SetParametersResult(
                    successful=False, reason=f"unknown parameter '{prm.name}'"
                )
            if (
                is_running()
                and not spec.runtime
                and from_ros(prm.value, spec.default) != proposed[prm.name]
            ):
                return SetParametersResult(
                    successful=False,
                    reason=f"parameter '{prm.name}' cannot change while the servo runs",
                )
            proposed[prm.name] = from_ros(prm.value, spec.default)
        try:
            validate(proposed)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    return on_set


def watch_parameters(node, values: dict, is_running, apply):
    """
    Validate every change to `values` whole (refused whole), then apply it.

    values: the node's flat values, updated in place; apply(values) runs after an accepted change.
    """
    node.add_on_set_parameters_callback(make_change_validator(node, lambda: values, is_running))

    def on_changed(params):
        for p in params:
            values[p.name] = from_ros(p.value, PARAMETER_TABLE[p.name].default)
        apply(values)
        node.get_logger().info(f"parameters changed: {[(p.name, p.value) for p in params]}")

    node.add_post_set_parameters_callback(on_changed)
