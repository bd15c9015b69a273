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

Crash safety: the bag is flushed every 0.25 s (sqlite3: a commit; MCAP: a chunk), so a
recorder killed with SIGKILL leaves what it wrote up to then; ``hydro-press-analyze`` reads
such a bag (without ``metadata.yaml``, an MCAP file cut short) with a warning.

Shutdown: on Ctrl-C, SIGTERM or an rclpy shutdown the recorder takes every message still
waiting in its subscriptions (the middleware has them: a reliable publisher counts them as
acknowledged) and closes the bag, which is then complete and readable.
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
from hydro_press_control.bag.writer import FLUSH_PERIOD_S, STORAGES, BagWriter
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
#: Longest time [s] the recorder takes waiting messages when it stops (see ``drain``).
DRAIN_DEADLINE_S = 1.0
#: Choices of the ``log_time`` parameter.
LOG_TIMES = ("auto", "header", "receive")
LOST_KEY = bag_progress.LOST_KEY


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
        self._gaps: dict[str, bag_progress.SequenceGaps] = {}
        self._written_steps = bag_progress.WrittenSteps()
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
        # what is written survives a SIGKILL up to the last flush (sqlite3 commit, MCAP chunk)
        self.create_timer(
            FLUSH_PERIOD_S, self._bag.flush, clock=Clock(clock_type=ClockType.STEADY_TIME)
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
        if self._closed:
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
        if info is not None:
            gaps = self._gaps.get(topic)
            if gaps is None:
                gaps = self._gaps[topic] = bag_progress.SequenceGaps()
            lost = gaps.take(int(info.get("publication_sequence_number") or 0))
            if lost:
                self.get_logger().warning(
                    f"{topic}: {lost} message(s) lost before this one ({gaps.lost} in all)"
                )
        self.write(topic, data, self._log_time(topic, data, info))
        if topic in self._step_topics:
            stamp = bag_progress.header_stamp_ns(data)
            if stamp is not None:
                self._written_steps.wrote(topic, stamp)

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
        try:
            if not self._bag.has_topic(topic):
                msgtype = msgtype or self._types.get(topic)
                if msgtype is None:
                    raise RecorderError(f"topic {topic} has no known message type")
                self._bag.add_topic(topic, msgtype, self._offered(topic))
            self._bag.write(topic, data, stamp_ns)
        except BagError as err:
            raise RecorderError(str(err)) from err
        self._count += 1
        if self._max_messages and self._count >= self._max_messages:
            self._finish()

    def _take_waiting(self, topic: str, limit: int | None = None) -> int:
        """Write up to ``limit`` messages waiting in ``topic``'s subscription; return how many."""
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
            self._record(topic, taken[0], taken[1] if len(taken) > 1 else None)
            taken_count += 1
        return taken_count

    def drain(self, deadline_s: float = DRAIN_DEADLINE_S) -> int:
        """Write the messages still waiting in the subscriptions; return how many.

        Works after the context has been shut down (the middleware keeps the messages).  It
        stops after ``deadline_s`` [s] (publishers that go on publishing cannot hold the stop
        up), with a warning; messages left behind then show as losses only if the publishers
        number them (``lost``).
        """
        end = time.monotonic() + deadline_s
        taken = 0
        pending = list(self._subscriptions_by_topic)
        while pending:
            topic = pending.pop(0)
            batch = self._take_waiting(topic, _BATCH)
            taken += batch
            if batch == _BATCH:
                pending.append(topic)  # more may wait: come back after the other topics
            if pending and time.monotonic() > end:
                self.get_logger().warning(
                    f"stopped taking waiting messages after {deadline_s:g} s ({taken} taken); "
                    "not emptied: " + ", ".join(sorted(set(pending)))
                )
                break
        return taken

    def close(self) -> None:
        """Drain the subscriptions and close the bag (idempotent)."""
        if self._closed:
            return
        drained = self.drain()
        lost = self.lost
        self._bag.set_custom_data(LOST_KEY, yaml.safe_dump(lost, default_flow_style=True).strip())
        uncounted = sorted(t for t, g in self._gaps.items() if g.unsupported)
        if uncounted:
            self.get_logger().warning(
                "losses not counted on " + ", ".join(uncounted) + ": the middleware gives no "
                "publication sequence numbers"
            )
        self._closed = True
        self._bag.close()
        counts = self._bag.counts
        self.get_logger().info(
            f"bag {self._bag.path} closed: {sum(counts.values())} message(s) on "
            f"{len(counts)} topic(s)"
            + (f", {drained} taken at shutdown" if drained else "")
            + (
                ", lost: " + ", ".join(f"{t} {n}" for t, n in lost.items())
                if lost
                else ", no message lost"
            )
        )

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
        rclpy.try_shutdown()
    shutdown.exit_now(status)
    return status


if __name__ == "__main__":
    sys.exit(main())
