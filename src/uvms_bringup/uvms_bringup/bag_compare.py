"""Compare two run bags message by message: ``uvms bag compare A B``.

The graph and the in-process twin are meant to record the same run bit for bit
(docs/architecture.md). This module says whether two bags do: topic by topic, the same
number of messages, the same stamps and the same **canonical CDR** (each message decoded
and encoded again by rosbags). A message that repeats the one before it on its topic
(the same stamp and bytes) is counted once: the lockstep graph re-sends a state or a
command while a peer has not answered it yet (the simulator while the planner re-plans
at a fault report, docs/architecture.md), and the report reads a stamp once too. Equal
raw bytes are taken as equal; differing raw bytes are not a difference by themselves:
rclpy's serializer leaves the alignment padding of CDR uninitialized, so two identical
messages can differ in those bytes (found by ``test/harness/test_determinism.py``), and
only those messages are decoded and compared in canonical CDR.

Two topics are left out by default, with their reason:

- ``/diagnostics``: its statuses carry wall-clock figures (the real-time factor, CPU
  times) and the graph's nodes publish it at 1 Hz of the steady clock;
- ``/uvms/visualization/markers``: published by planner_node for RViz in the graph only
  (the twin has no display).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from uvms_bringup.bag_reader import iter_raw, RawMessage
from uvms_msgs_py import names

#: Topics compared by default: every topic but these (see the module docstring).
IGNORED_BY_DEFAULT = (names.DIAGNOSTICS_TOPIC, names.VISUALIZATION_MARKERS_TOPIC)


def canonical(data: bytes, msgtype: str) -> bytes:
    """Return the canonical CDR of one message: decoded and encoded again by rosbags."""
    from uvms_bringup.bag_messages import typestore

    store = typestore()
    return bytes(store.serialize_cdr(store.deserialize_cdr(data, msgtype), msgtype))


def canonical_messages(bag: str | Path) -> dict[str, list[tuple[int, bytes]]]:
    """Return ``topic -> [(stamp ns, canonical CDR bytes)]`` of every message in ``bag``."""
    return {topic: [(m.stamp_ns, canonical(m.data, m.msgtype)) for m in messages]
            for topic, messages in _raw_messages(bag).items()}


def _raw_messages(bag: str | Path) -> dict[str, list[RawMessage]]:
    out: dict[str, list[RawMessage]] = {}
    for raw in iter_raw(bag):
        out.setdefault(raw.topic, []).append(raw)
    return out


def same_message(x: RawMessage, y: RawMessage) -> bool:
    """Whether two stored messages are the same: stamp, type and canonical CDR.

    Equal raw bytes are the same message; only differing bytes are decoded (most of a
    graph's and a twin's bytes are equal: the padding differs only where rclpy left it).
    """
    if x.stamp_ns != y.stamp_ns or x.msgtype != y.msgtype:
        return False
    return x.data == y.data or canonical(x.data, x.msgtype) == canonical(y.data, y.msgtype)


@dataclass(frozen=True)
class TopicComparison:
    """One topic of two bags: message counts and the first message that differs."""

    topic: str
    count_a: int  # messages, repeats counted once
    count_b: int
    first_difference: int | None  # index of the first differing message; None: equal
    repeats_a: int = 0  # messages equal to the one before them (lockstep re-sends)
    repeats_b: int = 0

    @property
    def equal(self) -> bool:
        """Whether the topic holds the same messages (stamps and canonical CDR) in both."""
        return self.count_a == self.count_b and self.first_difference is None

    def line(self) -> str:
        """One line for the terminal: the topic, its counts and the verdict."""
        repeats = (f' ({self.repeats_a} / {self.repeats_b} re-sent messages counted once)'
                   if self.repeats_a or self.repeats_b else '')
        if self.equal:
            return f'{self.topic}: {self.count_a} messages, identical{repeats}'
        if self.first_difference is None:
            return (f'{self.topic}: {self.count_a} against {self.count_b} messages '
                    f'(the shorter is a prefix of the longer){repeats}')
        return (f'{self.topic}: {self.count_a} against {self.count_b} messages, first '
                f'difference at message {self.first_difference}{repeats}')


def without_repeats(messages: list[RawMessage]) -> tuple[list[RawMessage], int]:
    """Drop each message that is the same as the one before it; return the rest, the count."""
    kept = [m for i, m in enumerate(messages) if i == 0 or not same_message(m, messages[i - 1])]
    return kept, len(messages) - len(kept)


def _first_difference(a: list[RawMessage], b: list[RawMessage]) -> int | None:
    # the counts are compared apart: a shorter topic is compared as a prefix
    return next((i for i, (x, y) in enumerate(zip(a, b, strict=False))
                 if not same_message(x, y)), None)


def compare_bags(a: str | Path, b: str | Path,
                 ignore: Iterable[str] = IGNORED_BY_DEFAULT) -> list[TopicComparison]:
    """Compare bags ``a`` and ``b`` on every topic of either, but ``ignore``, by name."""
    skip = set(ignore)
    first, second = _raw_messages(a), _raw_messages(b)
    out = []
    for topic in sorted((set(first) | set(second)) - skip):
        x, rx = without_repeats(first.get(topic, []))
        y, ry = without_repeats(second.get(topic, []))
        out.append(TopicComparison(topic, len(x), len(y), _first_difference(x, y), rx, ry))
    return out


def compare_main(a: str | Path, b: str | Path, ignore: Iterable[str] = IGNORED_BY_DEFAULT,
                 ) -> tuple[bool, list[str]]:
    """``uvms bag compare``: whether the bags are equal, and the lines to print."""
    topics = compare_bags(a, b, ignore)
    lines = [t.line() for t in topics]
    same = bool(topics) and all(t.equal for t in topics)
    messages = sum(t.count_a for t in topics)
    lines.append(f'{"identical" if same else "DIFFERENT"}: {len(topics)} topics, '
                 f'{messages} messages in {a}, compared in canonical CDR '
                 f'(left out: {", ".join(sorted(set(ignore))) or "nothing"})')
    return same, lines


__all__ = ['IGNORED_BY_DEFAULT', 'TopicComparison', 'canonical', 'canonical_messages',
           'compare_bags', 'compare_main', 'same_message', 'without_repeats']
