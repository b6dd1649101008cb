"""Compare two run bags message by message: ``uvms bag compare A B``.

The graph and the in-process twin are meant to record the same run bit for bit
(docs/architecture.md). This module says whether two bags do: topic by topic, the same
number of messages, the same stamps and the same **canonical CDR** (each message decoded
and encoded again by rosbags). Raw bytes are not compared: rclpy's serializer leaves the
alignment padding of CDR uninitialized, so two identical messages can differ in those
bytes (found by ``test/harness/test_determinism.py``).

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

from uvms_msgs_py import names

#: Topics compared by default: every topic but these (see the module docstring).
IGNORED_BY_DEFAULT = (names.DIAGNOSTICS_TOPIC, names.VISUALIZATION_MARKERS_TOPIC)


def canonical_messages(bag: str | Path) -> dict[str, list[tuple[int, bytes]]]:
    """Return ``topic -> [(stamp ns, canonical CDR bytes)]`` of every message in ``bag``."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[tuple[int, bytes]]] = {}
    with AnyReader([Path(bag)]) as reader:
        for conn, stamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            canonical = bytes(reader.typestore.serialize_cdr(msg, conn.msgtype))
            out.setdefault(conn.topic, []).append((stamp, canonical))
    return out


@dataclass(frozen=True)
class TopicComparison:
    """One topic of two bags: message counts and the first message that differs."""

    topic: str
    count_a: int
    count_b: int
    first_difference: int | None  # index of the first differing message; None: equal

    @property
    def equal(self) -> bool:
        """Whether the topic holds the same messages (stamps and canonical CDR) in both."""
        return self.count_a == self.count_b and self.first_difference is None

    def line(self) -> str:
        """One line for the terminal: the topic, its counts and the verdict."""
        if self.equal:
            return f'{self.topic}: {self.count_a} messages, identical'
        if self.count_a != self.count_b and self.first_difference is None:
            return (f'{self.topic}: {self.count_a} against {self.count_b} messages '
                    f'(the shorter is a prefix of the longer)')
        return (f'{self.topic}: {self.count_a} against {self.count_b} messages, first '
                f'difference at message {self.first_difference}')


def _first_difference(a: list[tuple[int, bytes]], b: list[tuple[int, bytes]]) -> int | None:
    # the counts are compared apart: a shorter topic is compared as a prefix
    return next((i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), None)


def compare_bags(a: str | Path, b: str | Path,
                 ignore: Iterable[str] = IGNORED_BY_DEFAULT) -> list[TopicComparison]:
    """Compare bags ``a`` and ``b`` on every topic of either, but ``ignore``, by name."""
    skip = set(ignore)
    first, second = canonical_messages(a), canonical_messages(b)
    return [TopicComparison(topic, len(first.get(topic, [])), len(second.get(topic, [])),
                            _first_difference(first.get(topic, []), second.get(topic, [])))
            for topic in sorted((set(first) | set(second)) - skip)]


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


__all__ = ['IGNORED_BY_DEFAULT', 'TopicComparison', 'canonical_messages', 'compare_bags',
           'compare_main']
