"""Message types and QoS of the run bags (no file I/O): rosbags' type store of Jazzy.

:func:`typestore`, :func:`msgtype_of`, :func:`message_class`, the stamp rules
(:func:`stamp_first`, :func:`cdr_stamp_ns`: a bag stores a message at its own sim time),
:func:`empty_float64_arrays` (what rosbags cannot read back) and the contract's QoS as
rosbags' :class:`~rosbags.interfaces.Qos` (:func:`contract_qos`).
"""

from __future__ import annotations

import importlib
import struct
from typing import Any

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.typesys import get_typestore, Stores

from uvms_msgs_py import names

_TYPESTORE = None


def typestore() -> Any:
    """Return the rosbags type store of ROS 2 Jazzy (message definitions and hashes)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


# --- message types -------------------------------------------------------------------------
def msgtype_of(msg_or_class: Any) -> str:
    """Return ``pkg/msg/Name`` of an rclpy message (instance or class)."""
    cls = msg_or_class if isinstance(msg_or_class, type) else type(msg_or_class)
    package = cls.__module__.split('.')[0]
    return f'{package}/msg/{cls.__name__}'


def message_class(msgtype: str) -> Any:
    """Return the rclpy message class of ``pkg/msg/Name`` (``ImportError`` if not built)."""
    package, kind, name = msgtype.split('/')
    module = importlib.import_module(f'{package}.{kind}')
    return getattr(module, name)


def stamp_first(msgtype: str) -> bool:
    """Return whether the type's first field is a ``Header`` or a ``Time`` (CDR offset 4)."""
    try:
        fields = message_class(msgtype).get_fields_and_field_types()
    except (ImportError, AttributeError, ValueError):
        return False
    first = next(iter(fields.values()), '')
    return first in ('std_msgs/Header', 'builtin_interfaces/Time')


def cdr_stamp_ns(data: bytes | memoryview) -> int | None:
    """Return the leading ``builtin_interfaces/Time`` of a CDR message in ns, or ``None``.

    Only meaningful for types where :func:`stamp_first` holds: after the 4-byte
    encapsulation header come ``int32 sec`` and ``uint32 nanosec`` (aligned at 0).
    """
    if len(data) < 12:
        return None
    kind = data[1]
    if kind == 0x01:  # CDR little endian
        sec, nsec = struct.unpack_from('<iI', data, 4)
    elif kind == 0x00:  # CDR big endian
        sec, nsec = struct.unpack_from('>iI', data, 4)
    else:
        return None
    if sec < 0 or nsec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nsec


def _kind(field_type: str) -> str | None:
    if field_type == 'sequence<double>' or field_type.startswith('sequence<double,'):
        return 'd'
    if field_type.startswith('sequence<') and '/' in field_type:
        return 's'
    if '/' in field_type and not field_type.startswith(('sequence<', 'string')):
        return 'm'
    return None


_PLANS: dict[type, tuple[tuple[str, str], ...]] = {}


def empty_float64_arrays(msg: Any, prefix: str = '') -> list[str]:
    """Return the paths of empty ``float64[]`` fields of an rclpy message (recursively).

    rclpy's CDR of an empty ``float64[]`` is rejected by rosbags' reader (TOOLCHAIN.md), so
    :meth:`BagWriter.write` refuses such messages; the contract NaN-fills instead.
    """
    cls = type(msg)
    plan = _PLANS.get(cls)
    if plan is None:
        plan = tuple(
            (name, kind)
            for name, ftype in cls.get_fields_and_field_types().items()
            if (kind := _kind(ftype)) is not None
        )
        _PLANS[cls] = plan
    found: list[str] = []
    for name, kind in plan:
        value = getattr(msg, name)
        if kind == 'd':
            if len(value) == 0:
                found.append(prefix + name)
        elif kind == 'm':
            found += empty_float64_arrays(value, f'{prefix}{name}.')
        else:
            for i, item in enumerate(value):
                found += empty_float64_arrays(item, f'{prefix}{name}[{i}].')
    return found


def header_stamp_ns(msg: Any) -> int | None:
    """Return an rclpy message's ``header.stamp`` (or ``Clock.clock``) in ns; None without."""
    stamp = getattr(getattr(msg, 'header', None), 'stamp', None)
    if stamp is None:
        stamp = getattr(msg, 'clock', None)
    if stamp is None or not hasattr(stamp, 'nanosec'):
        return None
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


# --- QoS -----------------------------------------------------------------------------------
_INFINITE = QosTime(0, 0)  # rosbag2: 0 = the middleware default (infinite)


def rosbags_qos(profile: Any) -> Qos:
    """Return the rosbags ``Qos`` of an rclpy ``QoSProfile`` (enum values are rmw's)."""
    return Qos(
        QosHistory(int(profile.history.value)),
        int(profile.depth),
        QosReliability(int(profile.reliability.value)),
        QosDurability(int(profile.durability.value)),
        _INFINITE,
        _INFINITE,
        QosLiveliness(int(profile.liveliness.value)),
        _INFINITE,
        False,
    )


def contract_qos(topic: str) -> list[Qos]:
    """Return the offered QoS of a contract topic (empty for a foreign topic)."""
    from uvms_msgs_py import qos

    for entry in names.TOPICS:
        if entry.name == topic:
            return [rosbags_qos(qos.PROFILES[entry.qos])]
    return []
