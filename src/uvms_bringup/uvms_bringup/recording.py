"""The recorder's core (no ROS import): one open bag, its counts, the loss check, the status.

``recorder_node`` is a thin lifecycle shell over :class:`Recording`: ``configure`` opens
it (the bag directory is created, every topic registered), ``activate`` feeds it the raw
messages, ``cleanup`` closes it (the loss check goes into the bag's metadata).

Loss check (``recorder.loss_check`` in the bag, ``/diagnostics``): ``recorded.<topic>``
(messages written), ``published.<topic>`` (the last count a publisher reported on
``/diagnostics`` under that key), ``grid_gaps.<topic>`` (missing control periods in the
stamps of the control-grid streams, :func:`uvms_bringup.metrics.grid_gaps`).
"""

from __future__ import annotations

from array import array
from collections.abc import Iterable
import subprocess
import time

from uvms_bringup import bag as bagmod
from uvms_bringup.metrics import grid_gaps
from uvms_bringup.recorder_parameters import CONTRACT_TYPES, RecorderConfig
from uvms_msgs_py import names

#: Streams published once per control period: their stamps must be on the control grid.
GRID_TOPICS: frozenset[str] = frozenset(
    t.name for t in names.TOPICS
    if t.qos == 'QOS_STREAM' and t.name != names.VISUALIZATION_MARKERS_TOPIC
)
STAMPS_NOTE = ('header.stamp (sim time of the message) where the type starts with a header '
               'or time, else the recorder sim clock at reception')


def git_revision(cwd: str | None = None) -> str:
    """Return ``git describe --always --dirty`` of ``cwd``, or ``'unknown'``."""
    try:
        out = subprocess.run(['git', 'describe', '--always', '--dirty', '--abbrev=40'],
                             cwd=cwd, capture_output=True, text=True, timeout=5, check=True)
        return out.stdout.strip() or 'unknown'
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


class Recording:
    """One bag being written: the configured topics, their stamps and counts.

    Parameters
    ----------
    config : RecorderConfig
        The validated parameters; the bag directory ``config.output_dir`` is created here.
    """

    def __init__(self, config: RecorderConfig) -> None:
        self.config = config
        meta = dict(config.metadata)
        if not meta.get('git_revision'):
            meta['git_revision'] = git_revision()
        meta['stamps'] = STAMPS_NOTE
        self.writer = bagmod.BagWriter(config.output_dir, meta,
                                       flush_period_s=config.flush_period_s)
        for topic in config.topics:
            self.writer.add_topic(topic, CONTRACT_TYPES[topic])
        self._stamps: dict[str, array[int]] = {}
        self.published: dict[str, int] = {}
        self._wall_start = time.monotonic()
        self.closed = False

    def stamps(self, topic: str) -> array[int] | None:
        """Return the stamp list the grid check keeps for ``topic`` (None: not a grid topic)."""
        if topic in GRID_TOPICS and bagmod.stamp_first(CONTRACT_TYPES[topic]):
            return self._stamps.setdefault(topic, array('q'))
        return None

    def take_published(self, values: Iterable[tuple[str, str]]) -> None:
        """Keep the ``published.<topic>`` counts of one ``/diagnostics`` status."""
        for key, value in values:
            if key.startswith('published.'):
                try:
                    self.published[key[len('published.'):]] = int(float(value))
                except ValueError:
                    continue

    def flush(self) -> None:
        """Flush a pending chunk (the topics fell silent: a SIGKILL then loses nothing)."""
        if not self.closed:
            self.writer.flush()

    def loss_check(self) -> dict[str, dict[str, int]]:
        """Return ``{topic: {recorded, published?, grid_gaps?, repeats?, outliers?}}`` now."""
        out: dict[str, dict[str, int]] = {}
        period_ns = round(self.config.control_period_s * 1e9) or None
        for topic in self.config.topics:
            entry = {'recorded': self.writer.counts.get(topic, 0)}
            if topic in self.published:
                entry['published'] = self.published[topic]
            if topic in self._stamps and len(self._stamps[topic]) > 1:
                gaps = grid_gaps(self._stamps[topic], period_ns)
                entry['grid_gaps'] = gaps.missing
                entry['repeats'] = gaps.repeats
                if gaps.outliers:  # stamps far out of sequence, recorded as they came
                    entry['outliers'] = gaps.outliers
            out[topic] = entry
        return out

    def status(self, recording: bool) -> tuple[bool, str, dict[str, object]]:
        """Return ``(warn, message, values)`` of the ``/diagnostics`` status now."""
        check = self.loss_check()
        state = 'recording' if recording else 'inactive (not recording)'
        values: dict[str, object] = {'bag': self.config.output_dir,
                                     'recording': 'yes' if recording else 'no'}
        problems = []
        for topic, entry in check.items():
            for key, value in entry.items():
                values[f'{key}.{topic}'] = value
            if entry.get('published', 0) > entry['recorded']:
                problems.append(f'{topic}: {entry["published"] - entry["recorded"]} behind')
            if entry.get('grid_gaps', 0) and topic != names.CLOCK_TOPIC:
                problems.append(f'{topic}: {entry["grid_gaps"]} grid gaps')
            if entry.get('outliers', 0):
                problems.append(f'{topic}: {entry["outliers"]} stamps out of sequence')
        # Streams no publisher reports a count for: their loss check is the grid alone.
        values['no_published_count'] = ', '.join(
            t for t, e in check.items() if t in GRID_TOPICS and 'published' not in e
            and e['recorded'] > 0) or '-'
        # A count snapshot can lag by a message in flight; grid gaps are real losses.
        return bool(problems), '; '.join([state, *problems]), values

    def close(self) -> dict[str, dict[str, int]]:
        """Write the loss check into the metadata and close the bag (idempotent)."""
        check = self.loss_check()
        if self.closed:
            return check
        self.closed = True
        self.writer.update_metadata({
            'recorder.loss_check': check,
            'recorder.wall_time_s': round(time.monotonic() - self._wall_start, 6),
        })
        self.writer.close()
        return check
