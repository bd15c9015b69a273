"""What a recorder has written and lost: the bookkeeping behind lossless recording (no ROS).

Lockstep handshake
------------------
The recorder publishes ``recorder_progress`` (``sensor_msgs/JointState``, see
:data:`PROGRESS_NAMES`): header stamp = the newest step ``a`` such that every message of the
per-step topics (:data:`STEP_TOPICS`) stamped up to ``a`` has been written to the bag.  The
plant publishes step ``k`` only when ``a >= t_(k - lead)`` (:func:`may_publish`), so that no
publisher ever holds more than ``lead`` unwritten steps in its history: with a publisher history
deeper than ``lead`` the reliable middleware delivers every sample however slowly the recorder
runs.  The recorder publishes its progress when it has advanced by ``lead / 2`` steps (so the
plant never waits on a recorder that keeps up) and, with its message count, on a timer (so a
plant that re-publishes a stalled step knows the recorder took the repetitions).

Loss accounting
---------------
Every message a subscription takes carries the middleware's publication sequence number: one
publisher numbers its samples 1, 2, 3, ...  :class:`SequenceGaps` counts the numbers skipped,
per topic, i.e. the samples that were published but never reached the recorder (overwritten in
a full history).  A topic with several publishers is handled as several interleaved streams.
"""

from __future__ import annotations

import statistics
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from hydro_press_control import topics
from hydro_press_control.bag import cdr

#: Topics that carry exactly one message per step in lockstep (repetitions aside): the signal
#: table's ``per_step`` topics (``/clock`` has no signals: it runs at the plant's clock_period).
STEP_TOPICS = tuple(spec.name for spec in topics.SIGNAL_TOPICS if spec.per_step)
#: Message types whose serialised form starts with a ``builtin_interfaces/Time`` stamp.
STAMPED_TYPES = frozenset({topics.FLUID_PRESSURE, topics.JOINT_STATE, topics.CLOCK})
PROGRESS_NAMES = topics.RECORDER_PROGRESS_NAMES
#: Value of a sequence number the middleware does not provide (``RMW_MESSAGE_INFO_...``).
SEQUENCE_UNSUPPORTED = 0
_UNSUPPORTED_MAX = (1 << 64) - 1
#: ``custom_data`` key of ``metadata.yaml``: the recorder's losses, a YAML mapping topic -> count.
LOST_KEY = "hydro_press_control.lost_messages"
_STAMP = struct.Struct("<iI")
_NS_PER_S = 1_000_000_000


def header_stamp_ns(data: bytes | memoryview) -> int | None:
    """The leading stamp [ns] of a serialised stamped message (None if too short)."""
    if len(data) < 4 + _STAMP.size:
        return None
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return sec * _NS_PER_S + nanosec


@dataclass(frozen=True)
class Progress:
    """One ``recorder_progress`` message."""

    stamp_ns: int  # newest step written whole [ns], -1: none
    recorder: str  # the recorder's fully qualified node name
    written: int  # messages written so far
    lost: int  # messages lost so far


def encode_progress(progress: Progress) -> bytes:
    """``recorder_progress`` as CDR bytes (a stamp of -1 is sent as 0 with stamp_valid = 0)."""
    valid = progress.stamp_ns >= 0
    return cdr.encode_joint_state(
        progress.stamp_ns if valid else 0,
        PROGRESS_NAMES,
        (float(progress.written), float(progress.lost), 1.0 if valid else 0.0),
        frame_id=progress.recorder,
    )


def decode_progress(data: bytes | memoryview) -> Progress:
    """A ``recorder_progress`` message; raises :class:`~hydro_press_control.bag.cdr.CdrError`."""
    stamp, frame_id, names, position, _velocity = cdr.decode_joint_state(data)
    if tuple(names) != PROGRESS_NAMES or len(position) != len(PROGRESS_NAMES):
        raise cdr.CdrError(f"recorder_progress names {names} are not {PROGRESS_NAMES}")
    written, lost, valid = position
    return Progress(stamp if valid > 0.5 else -1, frame_id, int(written), int(lost))


def may_publish(step: int, acknowledged_ns: int, lead: int, period_s: float) -> bool:
    """Whether the plant may publish step ``step`` given the recorder's progress.

    Parameters
    ----------
    step : int
        Index of the step to publish.
    acknowledged_ns : int
        The recorder's progress stamp [ns] (-1: nothing written yet).
    lead : int
        Steps the plant may run ahead of the recorder.
    period_s : float
        Step period Ts [s].
    """
    needed = step - lead
    return needed < 0 or acknowledged_ns >= topics.step_stamp_ns(needed, period_s)


@dataclass
class WrittenSteps:
    """The newest stamp written per step topic, and from it the recorder's progress."""

    newest: dict[str, int] = field(default_factory=dict)

    def wrote(self, topic: str, stamp_ns: int) -> None:
        """Note a message of ``topic`` stamped ``stamp_ns`` as written."""
        if stamp_ns > self.newest.get(topic, -1):
            self.newest[topic] = stamp_ns

    def progress(self, active: Iterable[str]) -> int:
        """The newest stamp up to which every ``active`` topic has been written (-1: none).

        Only topics written at least once count: a publisher that has not published yet (the
        controller's ``flow_command`` goes out only once it sees a subscriber) must not hold
        the plant back, or the step it waits for would never come.
        """
        stamps = [self.newest[topic] for topic in active if topic in self.newest]
        return min(stamps) if stamps else -1


class SequenceGaps:
    """Counts publication sequence numbers skipped on one topic (messages lost).

    Parameters
    ----------
    max_streams : int
        Most publishers tracked at once; the stream that advanced least recently is forgotten.
    """

    def __init__(self, max_streams: int = 16) -> None:
        self.max_streams = max_streams
        self.lost = 0
        self.received = 0
        self.unsupported = False
        #: the lowest sequence number taken (None: none yet)
        self.lowest: int | None = None
        self._expected: dict[int, int] = {}  # expected next number -> last use (a counter)

    def take(self, sequence: int) -> int:
        """Note a message with publication sequence number ``sequence``; return the newly lost.

        The number continues the stream that expects it; a number beyond what a stream expects
        continues that stream with a gap (the skipped numbers are lost); a number below every
        stream's (a new or restarted publisher) starts a stream.
        """
        self.received += 1
        if sequence in (SEQUENCE_UNSUPPORTED, _UNSUPPORTED_MAX) or sequence < 0:
            self.unsupported = True
            return 0
        if self.lowest is None or sequence < self.lowest:
            self.lowest = sequence
        gap = 0
        if sequence in self._expected:
            del self._expected[sequence]
        else:
            below = [e for e in self._expected if e < sequence]
            if below:
                nearest = max(below)
                gap = sequence - nearest
                del self._expected[nearest]
        self._expected[sequence + 1] = self.received
        while len(self._expected) > self.max_streams:
            oldest = min(self._expected, key=self._expected.__getitem__)
            del self._expected[oldest]
        self.lost += gap
        return gap


def parse_loss_report(text: str | None) -> dict[str, int] | None:
    """The losses stored under :data:`LOST_KEY` (None if absent or unreadable)."""
    if text is None:
        return None
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        return None
    if data is None:
        return {}
    if not isinstance(data, dict):
        return None
    try:
        return {str(k): int(v) for k, v in data.items()}
    except (TypeError, ValueError):
        return None


#: ``custom_data`` key of ``metadata.yaml``: per topic, at least how many messages were
#: published before the first one the recorder received (it matched the publisher late).
MISSED_AT_START_KEY = "hydro_press_control.missed_at_start"


def missed_at_start(gaps: Mapping[str, SequenceGaps]) -> dict[str, int]:
    """Topic -> messages published before the first one received (a lower bound).

    A publisher numbers its samples from 1: the lowest number received, less one, were
    published before the recorder matched the publisher (a volatile topic does not deliver
    them).  With several publishers only the earliest-numbered one counts (a lower bound).
    """
    return {
        topic: g.lowest - 1
        for topic, g in sorted(gaps.items())
        if g.lowest is not None and g.lowest > 1
    }


def loss_report(gaps: Mapping[str, SequenceGaps]) -> dict[str, int]:
    """Topic -> messages lost, for every topic that lost any."""
    return {topic: g.lost for topic, g in sorted(gaps.items()) if g.lost}


#: ``custom_data`` key of ``metadata.yaml``: gaps in per-step topics (a blackout), a YAML list
#: of ``{topic, after_ns, before_ns, periods}``: no message stamped strictly in between.
GAPS_KEY = "hydro_press_control.gaps"
#: A per-step topic is in a gap when consecutive stamps are more than this many of its periods
#: apart (the recorder's ``gap_periods`` parameter; this is its value in ``config/nodes.yaml``).
GAP_PERIODS = 20
#: Gaps kept per bag (more are counted, under ``count`` of the last entry's topic, not listed).
MAX_GAPS = 100
#: Stamp differences in one block of a topic's period estimate (see :class:`StampGaps`).
PERIOD_WINDOW = 64
#: Stamp differences needed before a topic's period is known (no gap is found before).
PERIOD_MIN_DIFFS = 8


@dataclass(frozen=True)
class StampGap:
    """No message of ``topic`` stamped between ``after_ns`` and ``before_ns``."""

    topic: str
    after_ns: int
    before_ns: int
    periods: int  # (before - after) / the topic's period


@dataclass
class _TopicPeriod:
    """One topic's last stamp and its period estimate."""

    last: int
    period: int = 0  # [ns], 0: not known yet
    diffs: list[int] = field(default_factory=list)


class StampGaps:
    """Finds blackouts in per-step topics from their header stamps (no ROS).

    A topic's period is learned from its own stamps: the median of its last
    :data:`PERIOD_WINDOW` positive differences between consecutive stamps (updated once per
    window; known after :data:`PERIOD_MIN_DIFFS`).  The median is the step period Ts in lockstep
    and the typical one in realtime, where the periods jitter, a step is skipped now and then and
    a topic may carry two messages a few nanoseconds apart (a safe-state command stamped just
    after the measurement's answer): none of these moves it, and no single long difference
    does.  A difference of more than ``periods`` periods is a gap.  Stamps that go backwards
    or repeat (a repetition, a restart) are not compared: the next stamp is compared with them.

    Parameters
    ----------
    periods : float
        Least difference between consecutive stamps, in periods, that is a gap (> 1).
    """

    def __init__(self, periods: float = GAP_PERIODS) -> None:
        if not periods > 1.0:
            raise ValueError(f"gap periods must be > 1, not {periods}")
        self.periods = periods
        self.gaps: list[StampGap] = []
        self.count = 0
        self._topics: dict[str, _TopicPeriod] = {}

    def period_ns(self, topic: str) -> int | None:
        """The learned period [ns] of ``topic`` (None: not known yet)."""
        state = self._topics.get(topic)
        return state.period if state is not None and state.period else None

    def take(self, topic: str, stamp_ns: int) -> StampGap | None:
        """Note a message of ``topic`` stamped ``stamp_ns``; return the gap it ends, if any."""
        state = self._topics.get(topic)
        if state is None:
            self._topics[topic] = _TopicPeriod(stamp_ns)
            return None
        last = state.last
        state.last = stamp_ns
        if stamp_ns <= last:
            return None
        step = stamp_ns - last
        period = state.period
        gap = None
        if period and step > self.periods * period:
            gap = StampGap(topic, last, stamp_ns, round(step / period))
            self.count += 1
            if len(self.gaps) < MAX_GAPS:
                self.gaps.append(gap)
        diffs = state.diffs
        diffs.append(step)
        if len(diffs) >= PERIOD_WINDOW or (not period and len(diffs) >= PERIOD_MIN_DIFFS):
            state.period = statistics.median_low(diffs)
            if len(diffs) >= PERIOD_WINDOW:
                diffs.clear()
        return gap

    def report(self) -> str:
        """The gaps as the YAML stored under :data:`GAPS_KEY` (:func:`parse_gaps_report`)."""
        import yaml

        return yaml.safe_dump(
            [
                {
                    "topic": g.topic,
                    "after_ns": g.after_ns,
                    "before_ns": g.before_ns,
                    "periods": g.periods,
                }
                for g in self.gaps
            ],
            default_flow_style=True,
        ).strip()


def parse_gaps_report(text: str | None) -> list[dict[str, Any]] | None:
    """The gaps stored under :data:`GAPS_KEY` (None if absent or unreadable).

    Returns
    -------
    list of dict or None
        ``{"topic": str, "after_ns": int, "before_ns": int, "periods": int}`` per gap.
    """
    if text is None:
        return None
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        return None
    if data is None:
        return []
    if not isinstance(data, list):
        return None
    try:
        return [
            {
                "topic": str(g["topic"]),
                "after_ns": int(g["after_ns"]),
                "before_ns": int(g["before_ns"]),
                "periods": int(g["periods"]),
            }
            for g in data
        ]
    except (KeyError, TypeError, ValueError):
        return None
