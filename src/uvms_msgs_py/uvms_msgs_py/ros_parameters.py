"""A node's parameter table declared on ROS (the ROS side of :mod:`.parameter_spec`).

One call per node: :func:`declare` declares every :class:`ParameterSpec` with its default,
type, range (where ROS holds one), description and read-only flag, and :func:`values`
reads them back as plain Python values for the node's config class.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import rcl_interfaces.msg as rcl
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from uvms_msgs_py.parameter_spec import DOUBLE, DOUBLE_ARRAY, INTEGER, ParameterSpec, STRING_ARRAY

# ROS infers no type from an empty array: the type of an empty default is given here.
_EMPTY = {DOUBLE_ARRAY: Parameter.Type.DOUBLE_ARRAY, STRING_ARRAY: Parameter.Type.STRING_ARRAY}


def descriptor(spec: ParameterSpec) -> rcl.ParameterDescriptor:
    """Return the ROS descriptor of one declaration (its range where ROS holds one)."""
    desc = rcl.ParameterDescriptor(description=spec.ros_description(),
                                   read_only=spec.read_only, dynamic_typing=spec.dynamic)
    lo, hi = spec.range[:2] if spec.range is not None else (None, None)
    if lo is not None and spec.type == INTEGER:
        desc.integer_range = [rcl.IntegerRange(from_value=int(lo), to_value=int(hi))]
    elif lo is not None and spec.type == DOUBLE:
        desc.floating_point_range = [rcl.FloatingPointRange(from_value=float(lo),
                                                            to_value=float(hi))]
    return desc


def declare(node: Node, table: Iterable[ParameterSpec]) -> dict[str, Any]:
    """Declare every parameter of ``table`` on ``node``; return the values set.

    ROS refuses a value outside a declared range here (``InvalidParameterValueException``).
    """
    table = tuple(table)
    for spec in table:
        default = _EMPTY[spec.type] if spec.default == [] else spec.default
        node.declare_parameter(spec.name, default, descriptor(spec))
    return values(node, table)


def values(node: Node, table: Iterable[ParameterSpec]) -> dict[str, Any]:
    """Return the parameters' present values (an unset empty array: left out)."""
    out: dict[str, Any] = {}
    for spec in table:
        try:
            value = node.get_parameter(spec.name).value
        except ParameterUninitializedException:
            continue
        out[spec.name] = list(value) if isinstance(value, list | tuple) else value
    return out
