"""``bag_recorder``: records the contract's topics into a rosbag2 bag where ``ros2 bag`` is absent.

Subscriptions are raw (``raw=True``): each message is written as the CDR bytes that arrived,
never re-serialised.  The bag is MCAP by default (``storage:=sqlite3`` on request) and carries
the publishers' offered QoS profiles and the message definitions, so that ``ros2 bag info`` and
``ros2 bag play`` accept it and any reader decodes it.

Parameters: ``RecorderNodeParameters`` (``hydro_press_control.node_parameters``: unit, range,
all read-only), values in ``config/nodes.yaml`` (section ``bag_recorder``), tabled in
``docs/nodes.md``; declared with one ``DeclaredParameters`` call like every node's.  The bag's
``output`` (default: ``hydro_press_<date>-<time>`` in the working directory, from the pattern
of the file; the ``strftime`` codes of any value are replaced by the start time) must not
exist; ``storage`` is ``mcap`` or ``sqlite3``; an empty ``topics``
records the contract's topics (``topics.CONTRACT_TOPICS``) and the nodes'
``<node>/effective_parameters``; relative names resolve in the recorder's namespace, and types
of topics outside the contract are taken from the ROS graph once a publisher appears.
``log_time`` is the bag time of each message: ``header`` (the header stamp of stamped
messages: exact step times in lockstep; reception time for unstamped ones or a stamp of 0),
``receive`` (the middleware's reception time, or the node's clock under ``use_sim_time``),
``auto`` (``header`` under ``use_sim_time``, else ``receive``).  A plant ``recorder_lead``
steps ahead waits up to ``progress_period`` for the next ``recorder_progress``.

Lossless recording: in lockstep the recorder publishes ``recorder_progress`` (see
``bag.progress``): the newest step of which every per-step topic has been written; the plant
does not run more than ``recorder_lead`` steps ahead of it, so no publisher history ever
overflows however slow the recorder is.  Every message's publication sequence number is
checked: numbers skipped are messages lost (a realtime run on an overloaded machine); they are
counted per topic, published in ``recorder_progress``, logged at close and stored in the bag
(custom data ``hydro_press_control.lost_messages`` in ``metadata.yaml``).

QoS: reliable and volatile for data topics, reliable and transient local (depth 1) for the
``effective_parameters`` topics, so that parameters published before the recorder started are
still received; a topic whose publishers all offer best effort is subscribed best effort.
``pressure_setpoint`` is subscribed a second time, transient local, for the first
``LATCHED_CATCH_UP_S`` seconds: the setpoints a latched publisher (the profile) sent before
the recorder started reach the bag too (each sample once: the two subscriptions' copies share
the publisher's source stamp and sequence number).

Crash safety: the bag is flushed every 0.25 s (sqlite3: a commit; MCAP: a chunk), so a
recorder killed with SIGKILL leaves what it wrote up to then; ``hydro-press-analyze`` reads
such a bag (without ``metadata.yaml``, an MCAP file cut short) with a warning.

Shutdown: on Ctrl-C, SIGTERM or an rclpy shutdown the recorder takes every message still
waiting in its subscriptions that the middleware received up to the stop (a reliable publisher
counts those as acknowledged) and closes the bag, which is then complete and readable.  The
stop is the instant the recorder stops spinning; a message received after it (its reception
time, else its source time, is later) ends its topic's drain and is not recorded (counted and
logged as received after the stop, not as lost), so publishers that go on publishing (a
realtime plant at 1 kHz) cannot hold the stop up: it lasts as long as writing what had
arrived.  ``DRAIN_DEADLINE_S`` is a safety bound for a storage too slow to write that: reached,
the recorder warns, naming the topics not emptied, and the messages left there are counted
(taken without being written) and reported as not written.

Gaps: a per-step topic whose consecutive stamps are more than ``gap_periods`` of its periods
apart (a blackout) is logged (WARNING, the first ``MAX_LOGGED_GAPS``) and listed in
``hydro_press_control.gaps``; the period is learned per topic from its stamps
(``bag.progress.StampGaps``: the median difference, so realtime jitter is no gap).
Samples published before the first one received on a topic (the recorder matched the publisher
late) are logged and stored in ``hydro_press_control.missed_at_start``.

Storage failures (a full disk, an I/O error): the recorder logs an ERROR naming the bag and
the reason, withdraws its ``recorder_progress`` publisher at once (a lockstep plant stops
waiting for it as soon as no recorder publishes progress), stops writing, closes the bag as of
its last flush (readable; see ``bag.writer``), reports per topic the messages it took but did
not write (in the log and, with the losses, in ``hydro_press_control.lost_messages``; the
reason in ``hydro_press_control.storage_error``) and exits with status 2.
"""

from __future__ import annotations

import importlib
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import rclpy
import yaml
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import NameValidationException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.task import Future
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime as _QosTime
from sensor_msgs.msg import JointState

from hydro_press_control import topics
from hydro_press_control.bag import progress as bag_progress
from hydro_press_control.bag.errors import BagError
from hydro_press_control.bag.typestore import DATA_QOS, LATCHED_QOS, check_known
from hydro_press_control.bag.writer import FLUSH_PERIOD_S, STORAGES, BagWriteError, BagWriter
from hydro_press_control.diagnostics import Level, Status
from hydro_press_control.node_parameters import NoCoreParameters, RecorderNodeParameters
from hydro_press_control.nodes import shutdown
from hydro_press_control.nodes.configured_node import stack_clock
from hydro_press_control.nodes.diagnostics import NodeDiagnostics
from hydro_press_control.nodes.qos import RECORDER_PROGRESS_QOS
from hydro_press_control.nodes.ros_parameters import (
    DeclaredParameters,
    NodeStartupError,
    parameter_files_in,
)
from hydro_press_control.nodes.spinning import (
    StopRequest,
    default_discovery_range,
    init_rclpy,
    shutdown_is_a_stop,
    spin,
)
from hydro_press_control.nodes.usage import exit_if_help
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    PlantParameters,
    ProfileParameters,
)

NODE_NAME = RecorderNodeParameters.NODE_NAME
#: Nodes whose ``~/effective_parameters`` are recorded by default.
PARAMETER_NODES = (
    PlantParameters.NODE_NAME,
    ControllerParameters.NODE_NAME,
    GovernorParameters.NODE_NAME,
    ProfileParameters.NODE_NAME,
)
_EFFECTIVE = topics.EFFECTIVE_PARAMETERS.removeprefix("~/")
_NS_PER_S = 1_000_000_000
#: Messages taken per subscription callback at most (then the other topics get their turn).
_BATCH = 256
#: Longest time [s] the recorder takes waiting messages when it stops (see ``drain``): a safety
#: bound for a storage too slow to write what arrived before the stop; a stop ends as soon as
#: every subscription is empty or has given a message received after the stop.
DRAIN_DEADLINE_S = 60.0
#: Gaps logged one by one at most (all are counted and stored).
MAX_LOGGED_GAPS = 10
#: After ``DRAIN_DEADLINE_S``: time [s] spent counting (not writing) the messages left.
COUNT_DEADLINE_S = 2.0
#: ``custom_data`` key of ``metadata.yaml``: why the storage failed (absent if it did not).
STORAGE_ERROR_KEY = "hydro_press_control.storage_error"
#: Time [s] the latched second subscription of :data:`LATCHED_DATA_TOPICS` lives after start.
LATCHED_CATCH_UP_S = 5.0
#: Data topics whose publishers may be latched (transient local): their history is caught up.
LATCHED_DATA_TOPICS = (topics.PRESSURE_SETPOINT,)
#: Choices of the ``log_time`` parameter.
LOG_TIMES = ("auto", "header", "receive")
LOST_KEY = bag_progress.LOST_KEY


#: A reception or source time more than this far [ns] after the stop is not on the system clock
#: (a middleware stamping by another clock): it is taken as unknown, i.e. received before.
_CLOCK_PLAUSIBLE_NS = 3600 * 1_000_000_000


def _received_after(info: dict[str, Any] | None, stop_ns: int) -> bool:
    """Whether a message (its info from the middleware) arrived after ``stop_ns`` [ns].

    The reception time, else the source time, on the system clock; a message of neither (or
    of an implausible one) is taken as received before: what the middleware holds of it was
    acknowledged, and is written.
    """
    if not info:
        return False
    for key in ("received_timestamp", "source_timestamp"):
        value = int(info.get(key) or 0)
        if 0 < value <= stop_ns + _CLOCK_PLAUSIBLE_NS:
            return value > stop_ns
    return False


class RecorderError(RuntimeError):
    """The recorder cannot start or record (bad parameter, existing output, unknown type)."""


def default_topics() -> dict[str, str]:
    """Relative topic name -> message type of everything recorded by default."""
    result = {spec.name: spec.msgtype for spec in topics.CONTRACT_TOPICS}
    for node in PARAMETER_NODES:
        result[f"{node}/{_EFFECTIVE}"] = topics.STRING
    return result


def is_parameter_topic(name: str) -> bool:
    """Whether ``name`` is an ``effective_parameters`` topic (transient local)."""
    return name.rstrip("/").endswith(f"/{_EFFECTIVE}") or name == _EFFECTIVE


def message_class(msgtype: str) -> type:
    """The rclpy message class of ``pkg/msg/Type``.

    Raises
    ------
    RecorderError
        If the type's Python package is not installed.
    """
    package, _, name = msgtype.rpartition("/")
    try:
        module = importlib.import_module(package.replace("/", "."))
        return getattr(module, name)
    except (ImportError, AttributeError) as err:
        raise RecorderError(f"message type {msgtype} is not installed: {err}") from err


def _duration(value: object) -> _QosTime:
    nanoseconds = int(getattr(value, "nanoseconds", 0))
    sec, nsec = divmod(nanoseconds, _NS_PER_S)
    return _QosTime(sec, nsec)


def offered_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile as the ``rosbags`` Qos recorded in ``metadata.yaml``."""

    def member(enum: Any, policy: object, fallback: str) -> Any:
        return enum.__members__.get(getattr(policy, "name", fallback), enum[fallback])

    return Qos(
        member(QosHistory, profile.history, "UNKNOWN"),
        int(profile.depth),
        member(QosReliability, profile.reliability, "UNKNOWN"),
        member(QosDurability, profile.durability, "UNKNOWN"),
        _duration(profile.deadline),
        _duration(profile.lifespan),
        member(QosLiveliness, profile.liveliness, "UNKNOWN"),
        _duration(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


class BagRecorder(Node):
    """Records topics into a rosbag2 bag; :meth:`write` is the per-message work."""

    def __init__(self, *, parameter_files: Sequence[Path] = (), **kwargs: Any) -> None:
        # No rosout: the recorder logs its summary after shutdown, when rosout is gone.
        kwargs.setdefault("enable_rosout", False)
        super().__init__(NODE_NAME, **stack_clock(kwargs))
        files = [*parameter_files, *parameter_files_in(kwargs.get("cli_args") or [])]
        pattern = RecorderNodeParameters.default().output
        try:
            self.parameters = DeclaredParameters(
                self,
                NoCoreParameters,
                RecorderNodeParameters,
                parameter_files=files,
                defaults={"output": time.strftime(pattern)},  # the start time names the bag
            )
        except NodeStartupError as err:
            # the recorder's message for a value rclpy refuses: "parameter <name>: <rclpy's>"
            if err.parameter is not None and err.__cause__ is not None:
                raise RecorderError(f"parameter {err.parameter}: {err.__cause__}") from err
            raise RecorderError(str(err)) from err
        config = self.parameters.config.node
        output, storage, log_time = config.output, config.storage, config.log_time
        # a pattern given by a file or the command line (config/nodes.yaml's own, say) is named
        # by the start time too
        output = time.strftime(output) if "%" in output else output
        requested = config.topics
        self._depth = config.qos_depth
        self._stop_after_s = config.stop_after_s
        self._max_messages = config.max_messages
        self._progress_period = config.progress_period
        if log_time not in LOG_TIMES:
            raise RecorderError(
                f"parameter log_time={log_time!r} is not one of: {', '.join(LOG_TIMES)}"
            )
        sim_time = bool(self.get_parameter("use_sim_time").value)
        self._header_time = log_time == "header" or (log_time == "auto" and sim_time)
        self._sim_time = sim_time
        if not output:
            raise RecorderError("parameter output must name the bag directory to create")
        if storage not in STORAGES:
            raise RecorderError(
                f"parameter storage={storage!r} is not one of: {', '.join(STORAGES)}"
            )
        try:
            self._bag = BagWriter(Path(output), storage)
        except BagError as err:
            raise RecorderError(str(err)) from err
        self._bag.set_custom_data("hydro_press_control.recorder", NODE_NAME)
        self.finished = Future()
        self._types: dict[str, str] = {}
        self._subscriptions_by_topic: dict[str, Subscription] = {}
        self._pending: dict[str, str | None] = {}
        self._count = 0
        self._closed = False
        self._lost: dict[str, int] = {}  # messages the middleware reports lost, per topic
        #: the storage failure that stopped the recording (None: none)
        self.failure: BagWriteError | None = None
        self._unwritten: dict[str, int] = {}  # taken but not written (storage failed, deadline)
        self._counting_only = False  # after the drain's deadline: take and count, not write
        self._catch_up: dict[str, Subscription] = {}  # latched second subscriptions
        self._seen: dict[str, set[tuple[int, int]]] = {}  # their samples, while they live
        self._gaps: dict[str, bag_progress.SequenceGaps] = {}
        self._written_steps = bag_progress.WrittenSteps()
        self._stamp_gaps = bag_progress.StampGaps(config.gap_periods)
        #: the stop instant [ns, system time] of a drain (None: not stopped)
        self._stop_ns: int | None = None
        self._after_stop: dict[str, int] = {}  # received after the stop: taken, not recorded
        self._step_topics = {self.resolve_topic_name(t) for t in bag_progress.STEP_TOPICS}
        self._active: list[str] = []
        self._sent: tuple[int, int, int] | None = None
        self._progress_pub: Publisher | None = None
        self._ticks = 0

        try:
            self._subscribe_all([n for n in requested if n])
        except BaseException:
            # A recorder that cannot start leaves no half-made bag behind (it made the folder).
            self._bag.close()
            shutil.rmtree(self._bag.path, ignore_errors=True)
            raise
        self._discovery = self.create_timer(0.5, self._discover_types) if self._pending else None
        self._catch_up_timer = (
            self.create_timer(
                LATCHED_CATCH_UP_S,
                self._end_catch_up,
                clock=Clock(clock_type=ClockType.STEADY_TIME),
            )
            if self._catch_up
            else None
        )
        # what is written survives a SIGKILL up to the last flush (sqlite3 commit, MCAP chunk)
        self.create_timer(
            FLUSH_PERIOD_S, self._flush, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        if self._progress_period > 0 and self.resolve_topic_name(topics.PRESSURE) in (
            self._subscriptions_by_topic
        ):
            # only a recorder of the plant's pressure can tell it how far it has written
            self._progress_pub = self.create_publisher(
                JointState, topics.RECORDER_PROGRESS, RECORDER_PROGRESS_QOS
            )
            self.create_timer(
                self._progress_period,
                self._on_progress_timer,
                clock=Clock(clock_type=ClockType.STEADY_TIME),
            )
        self._deadline = (
            self.create_timer(self._stop_after_s, self._on_deadline)
            if self._stop_after_s > 0
            else None
        )
        self.diagnostics = NodeDiagnostics(self, config.diagnostic_period)
        self.diagnostics.add("recorder", self._diagnose)
        self.get_logger().info(
            f"recording {len(self._subscriptions_by_topic)} topic(s)"
            + (f" (+{len(self._pending)} awaiting a publisher)" if self._pending else "")
            + f" into {self._bag.path} ({storage})"
        )

    # -- subscriptions ------------------------------------------------------------------------

    def _qos_for(self, topic: str) -> QoSProfile:
        latched = is_parameter_topic(topic)
        reliability = ReliabilityPolicy.RELIABLE
        publishers = self.get_publishers_info_by_topic(topic)
        if publishers and all(
            p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in publishers
        ):
            reliability = ReliabilityPolicy.BEST_EFFORT
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self._depth,  # latched too: changes in quick succession are all kept
            reliability=reliability,
            durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE),
        )

    def _subscribe_all(self, requested: list[str]) -> None:
        """Subscribe to ``requested`` (default: the contract); other types await a publisher."""
        known = {self.resolve_topic_name(n): t for n, t in default_topics().items()}
        names = []
        for name in requested:
            try:
                names.append(self.resolve_topic_name(name))
            except Exception as err:
                raise RecorderError(
                    f"parameter topics: invalid topic name {name!r}: {err}"
                ) from err
        wanted = known if not names else {n: known.get(n) for n in names}
        for full, msgtype in wanted.items():
            if msgtype is None and is_parameter_topic(full):
                msgtype = topics.STRING
            if msgtype is None:
                self._pending[full] = None
            else:
                self._subscribe(full, msgtype)

    def _subscribe(self, topic: str, msgtype: str) -> None:
        try:
            check_known(msgtype)
        except BagError as err:
            raise RecorderError(f"cannot record {topic}: {err}") from err
        cls = message_class(msgtype)
        self._types[topic] = msgtype
        self._subscriptions_by_topic[topic] = self.create_subscription(
            cls,
            topic,
            # rclpy calls a two-argument callback with the message info; its hint has one
            cast(Any, lambda data, info, name=topic: self._on_message(name, data, info)),
            self._qos_for(topic),
            raw=True,
            event_callbacks=SubscriptionEventCallbacks(
                message_lost=cast(Any, lambda status, name=topic: self._on_lost(name, status))
            ),
        )
        if topic in {self.resolve_topic_name(t) for t in LATCHED_DATA_TOPICS}:
            latched = self._qos_for(topic)
            latched.durability = DurabilityPolicy.TRANSIENT_LOCAL
            self._seen[topic] = set()
            self._catch_up[topic] = self.create_subscription(
                cls,
                topic,
                cast(Any, lambda data, info, name=topic: self._record(name, data, info)),
                latched,
                raw=True,
                # no event handlers (no incompatible-QoS log for a volatile publisher)
                event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False),
            )

    def _end_catch_up(self) -> None:
        """The latched history had its time: back to the volatile subscriptions alone."""
        for subscription in self._catch_up.values():
            self.destroy_subscription(subscription)
        self._catch_up.clear()
        self._seen.clear()
        if self._catch_up_timer is not None:
            self._catch_up_timer.cancel()

    def _duplicate(self, topic: str, info: dict[str, Any] | None) -> bool:
        """Whether a latched topic's sample came already (through its other subscription)."""
        seen = self._seen.get(topic)
        if seen is None or not info:
            return False
        key = (
            int(info.get("source_timestamp") or 0),
            int(info.get("publication_sequence_number") or 0),
        )
        if key in seen:
            return True
        seen.add(key)
        return False

    def _on_lost(self, topic: str, status: object) -> None:
        self._lost[topic] = self._lost.get(topic, 0) + int(getattr(status, "total_count_change", 0))

    def _diagnose(self, status: Status) -> None:
        status.add("bag", self._bag.path)
        status.add("messages", self._count)
        status.add("topics", len(self._subscriptions_by_topic))
        status.add("awaiting_type", len(self._pending))
        # lost before recording: reported by the middleware, or skipped sequence numbers
        lost = dict(self._lost)
        for topic, gaps in self._gaps.items():
            lost[topic] = max(lost.get(topic, 0), gaps.lost)
        dropped = sum(lost.values())
        status.add("dropped", dropped)
        for topic, count in sorted(lost.items()):
            if count:
                status.add(f"dropped {topic}", count)
        if self.failure is not None:
            status.summary(Level.ERROR, f"recording stopped: {self.failure.reason}")
        elif self._closed:
            status.summary(Level.OK, "bag closed")
        elif dropped:
            status.summary(Level.ERROR, f"{dropped} message(s) lost before recording")
        else:
            status.summary(Level.OK, f"{self._count} message(s) recorded")

    def _discover_types(self) -> None:
        graph = dict(self.get_topic_names_and_types())
        for topic in list(self._pending):
            types = graph.get(topic)
            if not types:
                continue
            del self._pending[topic]
            try:
                self._subscribe(topic, types[0])
                self.get_logger().info(f"recording {topic} ({types[0]})")
            except RecorderError as err:
                self.get_logger().error(str(err))
        if not self._pending and self._discovery is not None:
            self._discovery.cancel()

    def _on_message(self, topic: str, data: bytes, info: dict[str, Any] | None = None) -> None:
        self._record(topic, data, info)
        # Take what else waits on this topic now: one executor round per burst, not per message.
        self._take_waiting(topic, _BATCH)

    def _log_time(self, topic: str, data: bytes, info: dict[str, Any] | None) -> int:
        """Bag time [ns] of a message (see the ``log_time`` parameter)."""
        if self._header_time and self._types.get(topic) in bag_progress.STAMPED_TYPES:
            stamp = bag_progress.header_stamp_ns(data)
            if stamp:
                return stamp
        if not self._sim_time and info:
            received = int(info.get("received_timestamp") or 0)
            if received > 0:
                return received
        return self.get_clock().now().nanoseconds

    def _record(self, topic: str, data: bytes, info: dict[str, Any] | None) -> None:
        """Write a message taken from a subscription: bag time, loss count, step progress."""
        if self._duplicate(topic, info):
            return
        if self.failure is not None or self._counting_only:  # taken, not written: counted
            self._unwritten[topic] = self._unwritten.get(topic, 0) + 1
            return
        if info is not None:
            gaps = self._gaps.get(topic)
            if gaps is None:
                gaps = self._gaps[topic] = bag_progress.SequenceGaps()
            lost = gaps.take(int(info.get("publication_sequence_number") or 0))
            if lost:
                self.get_logger().warning(
                    f"{topic}: {lost} message(s) lost before this one ({gaps.lost} in all)"
                )
        try:
            self.write(topic, data, self._log_time(topic, data, info))
        except RecorderError:
            if not self.stopped_by_storage:  # write() may just have stopped the recording
                raise
            return
        if topic in self._step_topics:
            stamp = bag_progress.header_stamp_ns(data)
            if stamp is not None:
                self._written_steps.wrote(topic, stamp)
                gap = self._stamp_gaps.take(topic, stamp)
                if gap is not None and self._stamp_gaps.count <= MAX_LOGGED_GAPS:
                    self.get_logger().warning(
                        f"gap in {topic}: no message stamped between {gap.after_ns * 1e-9:.6f} s "
                        f"and {gap.before_ns * 1e-9:.6f} s ({gap.periods} periods of "
                        f"{(self._stamp_gaps.period_ns(topic) or 0) * 1e-6:.6g} ms)"
                        + (
                            "; further gaps are counted and stored, not logged"
                            if self._stamp_gaps.count == MAX_LOGGED_GAPS
                            else ""
                        )
                    )

    # -- progress -----------------------------------------------------------------------------

    @property
    def lost(self) -> dict[str, int]:
        """Topic -> messages lost so far (topics that lost any)."""
        return bag_progress.loss_report(self._gaps)

    def progress(self) -> bag_progress.Progress:
        """The recorder's progress now (what ``recorder_progress`` says)."""
        return bag_progress.Progress(
            self._written_steps.progress(self._active),
            self.get_fully_qualified_name(),
            self._count,
            sum(g.lost for g in self._gaps.values()),
        )

    def _publish_progress(self) -> None:
        """Publish ``recorder_progress`` if it changed since the last one."""
        current = self.progress()
        key = (current.stamp_ns, current.written, current.lost)
        if key == self._sent or self._progress_pub is None:
            return
        self._sent = key
        try:
            self._progress_pub.publish(bag_progress.encode_progress(current))
        except Exception:
            pass

    def _on_progress_timer(self) -> None:
        if self._ticks % 50 == 0:
            # the per-step topics that have a publisher hold the progress back
            self._active = sorted(
                t
                for t in self._step_topics
                if t in self._subscriptions_by_topic
                and self._subscriptions_by_topic[t].get_publisher_count() > 0
            )
        self._ticks += 1
        self._publish_progress()

    @property
    def stopped_by_storage(self) -> bool:
        """Whether a storage failure (full disk, I/O error) stopped the recording."""
        return self.failure is not None

    def _flush(self) -> None:
        try:
            self._bag.flush()
        except BagWriteError as err:
            self._storage_failed(err)

    def _storage_failed(self, err: BagWriteError) -> None:
        """The storage failed: stop recording, release a lockstep plant, stop the node."""
        if self.failure is not None:
            return
        self.failure = err
        for topic, count in err.lost.items():
            self._unwritten[topic] = self._unwritten.get(topic, 0) + count
        if self._progress_pub is not None:
            # a plant waits only while a recorder publishes progress: this one no longer does
            self.destroy_publisher(self._progress_pub)
            self._progress_pub = None
        self.get_logger().error(f"recording stopped: {err}; the bag is closed as of its last flush")
        self._finish()

    def _on_deadline(self) -> None:
        self.get_logger().info(f"stop_after_s = {self._stop_after_s} s reached")
        self._finish()

    def _finish(self) -> None:
        if not self.finished.done():
            self.finished.set_result(self._count)

    # -- the per-message work -----------------------------------------------------------------

    @property
    def bag_path(self) -> Path:
        """The bag directory being written."""
        return self._bag.path

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._count

    def _offered(self, topic: str) -> list[Qos]:
        try:
            publishers = self.get_publishers_info_by_topic(topic)
        except Exception:
            publishers = []
        if publishers:
            return [offered_qos(p.qos_profile) for p in publishers]
        return [LATCHED_QOS if is_parameter_topic(topic) else DATA_QOS]

    def write(self, topic: str, data: bytes, stamp_ns: int, msgtype: str | None = None) -> None:
        """Append one serialised message of ``topic`` at bag time ``stamp_ns``.

        The topic is registered in the bag on its first message, with the QoS profiles its
        publishers offer.  ``msgtype`` is needed only for a topic that is not subscribed.

        Raises
        ------
        RecorderError
            If the topic's type is unknown or the bag is closed.
        """
        if self._closed:
            raise RecorderError(f"bag {self._bag.path} is closed; {topic} not recorded")
        if self.failure is not None:
            raise RecorderError(f"bag {self._bag.path}: recording stopped ({self.failure.reason})")
        try:
            if not self._bag.has_topic(topic):
                msgtype = msgtype or self._types.get(topic)
                if msgtype is None:
                    raise RecorderError(f"topic {topic} has no known message type")
                self._bag.add_topic(topic, msgtype, self._offered(topic))
            self._bag.write(topic, data, stamp_ns)
        except BagWriteError as err:
            self._storage_failed(err)
            raise RecorderError(str(err)) from err
        except BagError as err:
            raise RecorderError(str(err)) from err
        self._count += 1
        if self._max_messages and self._count >= self._max_messages:
            self._finish()

    def _take_waiting(
        self, topic: str, limit: int | None = None, subscription: Subscription | None = None
    ) -> tuple[int, bool]:
        """Write up to ``limit`` messages waiting in ``topic``'s subscription.

        Returns how many, and whether the stop was reached: during a drain (:meth:`drain`) a
        message received after the stop is taken but not recorded, and ends the
        subscription's drain (it is counted in :attr:`after_stop`).
        """
        if subscription is None:
            subscription = self._subscriptions_by_topic[topic]
        taken_count = 0
        while limit is None or taken_count < limit:
            try:
                taken = subscription.handle.take_message(subscription.msg_type, True)
            except Exception as err:
                self.get_logger().warning(f"cannot take from {topic}: {err}")
                break
            if taken is None:
                break
            info = taken[1] if len(taken) > 1 else None
            if self._stop_ns is not None and _received_after(info, self._stop_ns):
                self._after_stop[topic] = self._after_stop.get(topic, 0) + 1
                return taken_count, True
            self._record(topic, taken[0], info)
            taken_count += 1
        return taken_count, False

    def drain(
        self,
        deadline_s: float = DRAIN_DEADLINE_S,
        count_s: float = COUNT_DEADLINE_S,
        stop_ns: int | None = None,
    ) -> int:
        """Write the messages the middleware received up to the stop and still holds.

        The stop is ``stop_ns`` [ns, system time], default the first drain's start.  Each
        subscription is taken until it is empty or gives a message received after the stop
        (then that topic is done: publishers that go on publishing do not hold the stop up).
        Returns how many were taken before the stop.  Works after the context has been shut
        down (the middleware keeps the messages).  ``deadline_s`` [s] is a safety bound for a
        storage too slow to write them: reached, the recorder warns, naming the topics not
        emptied, then for up to ``count_s`` [s] takes what is left without writing it, counted
        as not written (``unwritten``).
        """
        if self._stop_ns is None:
            self._stop_ns = stop_ns if stop_ns is not None else time.time_ns()
        taken, pending = self._drain_for(deadline_s)
        if pending:
            before = sum(self._unwritten.values())
            counting = self.failure is None
            if counting:
                self._counting_only = True
            left, still = self._drain_for(count_s)
            self._counting_only = False
            not_written = sum(self._unwritten.values()) - before
            self.get_logger().warning(
                f"stopped taking waiting messages after {deadline_s:g} s ({taken} taken); "
                "not emptied: "
                + ", ".join(pending)
                + f"; {not_written} more taken without writing"
                + (" and more still waiting on " + ", ".join(sorted(set(still))) if still else "")
            )
            taken += left
        return taken

    def _drain_for(self, deadline_s: float) -> tuple[int, list[str]]:
        """Take waiting messages, topic by topic, until all are empty or ``deadline_s`` passes.

        Returns the messages taken and the topics not emptied.
        """
        end = time.monotonic() + deadline_s
        taken = 0
        # the latched catch-up subscriptions too: they may hold samples from before the start
        pending = [
            *((topic, sub) for topic, sub in self._subscriptions_by_topic.items()),
            *((topic, sub) for topic, sub in self._catch_up.items()),
        ]
        while pending:
            topic, subscription = pending.pop(0)
            batch, stopped = self._take_waiting(topic, _BATCH, subscription)
            taken += batch
            if batch == _BATCH and not stopped:  # more may wait: come back after the others
                pending.append((topic, subscription))
            if pending and time.monotonic() > end:
                break
        return taken, sorted({topic for topic, _ in pending})

    @property
    def after_stop(self) -> dict[str, int]:
        """Topic -> messages taken at the drain that the middleware received after the stop."""
        return dict(sorted(self._after_stop.items()))

    @property
    def unwritten(self) -> dict[str, int]:
        """Topic -> messages taken from the middleware but not written to the bag."""
        return {t: n for t, n in sorted(self._unwritten.items()) if n}

    def _store_losses(self) -> dict[str, int]:
        """Losses (before recording, and taken but not written) into the bag's custom data."""
        lost = self.lost
        for topic, count in self.unwritten.items():  # the bag lacks these too
            lost[topic] = lost.get(topic, 0) + count
        lost = dict(sorted(lost.items()))
        self._bag.set_custom_data(LOST_KEY, yaml.safe_dump(lost, default_flow_style=True).strip())
        if self.failure is not None:
            self._bag.set_custom_data(STORAGE_ERROR_KEY, self.failure.reason)
        self._bag.set_custom_data(bag_progress.GAPS_KEY, self._stamp_gaps.report())
        missed = self.missed_at_start
        self._bag.set_custom_data(
            bag_progress.MISSED_AT_START_KEY,
            yaml.safe_dump(missed, default_flow_style=True).strip(),
        )
        return lost

    @property
    def missed_at_start(self) -> dict[str, int]:
        """Data topic -> messages published before the first one received (a lower bound)."""
        return {
            topic: count
            for topic, count in bag_progress.missed_at_start(self._gaps).items()
            if not is_parameter_topic(topic)  # latched depth 1: earlier values are replaced
        }

    def close(self) -> None:
        """Drain the subscriptions and close the bag (idempotent)."""
        if self._closed:
            return
        drained = self.drain()
        lost = self._store_losses()
        uncounted = sorted(t for t, g in self._gaps.items() if g.unsupported)
        if uncounted:
            self.get_logger().warning(
                "losses not counted on " + ", ".join(uncounted) + ": the middleware gives no "
                "publication sequence numbers"
            )
        self._closed = True

        def failed_at_close(err: BagWriteError) -> None:
            nonlocal lost
            self.failure = err
            for topic, count in err.lost.items():
                self._unwritten[topic] = self._unwritten.get(topic, 0) + count
            lost = self._store_losses()

        try:
            self._bag.close(on_failure=failed_at_close)
        finally:
            counts = self._bag.counts
            summary = (
                f"bag {self._bag.path} closed: {sum(counts.values())} message(s) on "
                f"{len(counts)} topic(s)"
                + (f", {drained} taken at shutdown" if drained and self.failure is None else "")
                + (
                    f", {sum(self._after_stop.values())} received after the stop not recorded"
                    if self._after_stop
                    else ""
                )
                + (
                    ", lost: " + ", ".join(f"{t} {n}" for t, n in lost.items())
                    if lost
                    else ", no message lost"
                    + (" after the first of each topic" if self.missed_at_start else "")
                )
                + (
                    f", {self._stamp_gaps.count} gap(s) in per-step topics"
                    if self._stamp_gaps.count
                    else ""
                )
            )
            missed = self.missed_at_start
            if missed:
                self.get_logger().warning(
                    "published before the first message recorded (the recorder matched the "
                    "publisher late; not counted as lost): "
                    + ", ".join(f"{t} {n}" for t, n in missed.items())
                )
            if self.failure is not None:
                self.get_logger().error(
                    f"{summary}; recording stopped early: {self.failure.reason}; not written: "
                    + (", ".join(f"{t} {n}" for t, n in self.unwritten.items()) or "none")
                )
            else:
                self.get_logger().info(summary)

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        try:
            self.close()
        except (BagError, RecorderError) as err:
            self.get_logger().error(f"closing the bag failed: {err}")
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Run the recorder until Ctrl-C, SIGTERM, shutdown or a stop condition; close the bag."""
    exit_if_help(NODE_NAME, __doc__, args)
    shutdown.stop_quietly_while_starting()
    default_discovery_range()
    init_rclpy(NODE_NAME, None if args is None else list(args))
    node = None
    status = 0
    # From here on a signal is a stop: once the bag exists it must be closed, not abandoned.
    stop = StopRequest()
    shutdown.on_signal(stop.request)
    try:
        with shutdown_is_a_stop():
            try:
                node = BagRecorder(parameter_files=parameter_files_in(args))
                stop.forward(node.finished)
                executor = SingleThreadedExecutor(context=node.context)
                try:
                    # In slices, so that a signal's handler runs within 0.25 s however quiet
                    # the topics are (it runs in this thread, between two waits of the executor).
                    spin(node, executor, until=node.finished)
                finally:
                    executor.shutdown()
            except (RecorderError, NameValidationException) as err:
                print(f"{NODE_NAME}: error: {err}", file=sys.stderr)
                status = 2
    finally:
        if node is not None:
            node.destroy_node()
            if node.failure is not None:
                status = 2
        rclpy.try_shutdown()
    shutdown.exit_now(status)
    return status


if __name__ == "__main__":
    sys.exit(main())
