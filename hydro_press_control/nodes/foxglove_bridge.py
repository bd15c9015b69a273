"""``hydro-press-foxglove``: the stack's topics live in Foxglove, without a ROS installation.

A small rclpy node subscribes to every topic of the contract (``topics.CONTRACT_TOPICS``, in
the press's namespace) and to ``/diagnostics``, and forwards each message, as the CDR bytes it
arrived in, to a Foxglove WebSocket server (the ``foxglove-sdk`` package): one channel per
topic, ``message_encoding`` ``cdr`` with the message's ``ros2msg`` definition as its schema, so
Foxglove decodes them as it decodes a ROS 2 bridge's.  Open Foxglove, connect to
``ws://127.0.0.1:8765`` and import ``config/foxglove/press.json`` for the press's panels.

Subscriptions are best effort and volatile: they match every publisher (a reliable or a
best-effort driver alike) and ask nothing of the loop; a viewer that falls behind drops
samples, never the loop's messages.  The bridge takes CPU from the loop's processes only
when they leave it some: it lowers its own scheduling priority (``--nice``, default 10), and
forwards at most ``--max-rate`` messages per second and topic (default 100 Hz, what a plot on
a screen shows; 0: every message), so a 1 kHz loop costs the viewer's client a tenth.

Usage::

    hydro-press-foxglove [--host 127.0.0.1] [--port 8765] [--namespace /press1]
                         [--max-rate 100] [--nice 10]
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hydro_press_control import topics
from hydro_press_control.bag.typestore import message_definition
from hydro_press_control.nodes import shutdown
from hydro_press_control.nodes.bag_recorder import message_class
from hydro_press_control.nodes.spinning import (
    default_discovery_range,
    init_rclpy,
    spin_until_signal,
)

PROGRAM = "hydro-press-foxglove"
NODE_NAME = "foxglove_bridge"
DIAGNOSTICS = ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
#: Matches every publisher, reliable or not; a slow viewer drops samples, not the loop.
VIEWER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)


def bridged_topics(namespace: str) -> dict[str, str]:
    """Full topic name -> message type of what the bridge serves (the contract, diagnostics)."""
    ns = namespace.rstrip("/")
    if ns and not ns.startswith("/"):
        ns = "/" + ns
    # the clock too is the namespace's (every node of the press remaps /clock into it)
    served = {f"{ns}/{spec.name.lstrip('/')}": spec.msgtype for spec in topics.CONTRACT_TOPICS}
    served[DIAGNOSTICS[0]] = DIAGNOSTICS[1]
    return served


class FoxgloveBridge(Node):
    """Forwards the served topics' CDR messages to Foxglove channels (one per topic)."""

    def __init__(self, namespace: str = "", max_rate: float = 0.0, **kwargs: Any) -> None:
        import foxglove  # the live-view extra: only this node needs it

        super().__init__(NODE_NAME, **kwargs)
        #: Least time between two forwarded messages of a topic [ns] (0: forward every one).
        self._min_interval_ns = int(1e9 / max_rate) if max_rate > 0 else 0
        self._last_ns: dict[str, int] = {}
        self.forwarded: dict[str, int] = {}
        #: Messages received but not forwarded (over ``max_rate``), per topic.
        self.thinned: dict[str, int] = {}
        self._channels: dict[str, Any] = {}
        for topic, msgtype in bridged_topics(namespace).items():
            definition, _hash = message_definition(msgtype)
            schema = foxglove.Schema(
                name=msgtype, encoding="ros2msg", data=definition.encode("utf-8")
            )
            self._channels[topic] = foxglove.Channel(topic, message_encoding="cdr", schema=schema)
            self.forwarded[topic] = 0
            self.thinned[topic] = 0
            self.create_subscription(
                message_class(msgtype), topic, self._forwarder(topic), VIEWER_QOS, raw=True
            )

    def _forwarder(self, topic: str) -> Callable[[bytes], None]:
        channel = self._channels[topic]

        def forward(data: bytes) -> None:
            now = self.get_clock().now().nanoseconds
            last = self._last_ns.get(topic)
            if last is not None and 0 <= now - last < self._min_interval_ns:
                self.thinned[topic] += 1
                return
            self._last_ns[topic] = now
            channel.log(data, log_time=now)
            self.forwarded[topic] += 1

        return forward


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser (ROS arguments after ``--ros-args`` go to rclpy)."""
    parser = argparse.ArgumentParser(
        prog=PROGRAM,
        description="Serve the press's topics to Foxglove over its WebSocket protocol "
        "(then connect Foxglove to ws://HOST:PORT and import config/foxglove/press.json).",
    )
    parser.add_argument("--host", default="127.0.0.1", help="address to serve on")
    parser.add_argument("--port", type=int, default=8765, help="port (0: any free one)")
    parser.add_argument(
        "--namespace", default="", help="namespace of the press's nodes (default: the root)"
    )
    parser.add_argument(
        "--max-rate",
        type=float,
        default=100.0,
        help="forward at most this many messages per second and topic [Hz] (0: all; default 100)",
    )
    parser.add_argument(
        "--nice",
        type=int,
        default=10,
        help="raise the bridge's niceness by this much (0-19; default 10): the loop's "
        "processes come first",
    )
    return parser


def start_server(host: str, port: int) -> Any:
    """The Foxglove WebSocket server on ``host:port`` (``port`` 0: a free one)."""
    import foxglove

    return foxglove.start_server(name="hydro_press_control", host=host, port=port)


def main(args: Sequence[str] | None = None) -> int:
    """Run the bridge until Ctrl-C or SIGTERM."""
    argv = list(sys.argv[1:] if args is None else args)
    own = argv[: argv.index("--ros-args")] if "--ros-args" in argv else argv
    parser = build_parser()
    options = parser.parse_args(own)
    if not options.max_rate >= 0:
        parser.error(f"--max-rate must be >= 0 Hz (got {options.max_rate})")
    if not 0 <= options.nice <= 19:
        parser.error(f"--nice must be 0-19 (got {options.nice})")
    try:
        import foxglove  # noqa: F401
    except ImportError:
        print(
            f"{PROGRAM}: error: the foxglove-sdk package is not installed "
            '(pip install "hydro_press_control[live]")',
            file=sys.stderr,
        )
        return 2
    if options.nice:
        os.nice(options.nice)
    shutdown.stop_quietly_while_starting()
    default_discovery_range()
    init_rclpy(PROGRAM, [PROGRAM, *argv[len(own) :]])
    try:
        server = start_server(options.host, options.port)
    except Exception as err:  # the SDK raises its own error types for a busy port
        print(f"{PROGRAM}: error: cannot serve on {options.host}:{options.port}: {err}")
        rclpy.try_shutdown()
        return 2
    node = FoxgloveBridge(options.namespace, max_rate=options.max_rate)
    print(f"{PROGRAM}: serving on ws://{options.host}:{server.port}", flush=True)
    try:
        spin_until_signal(node)
    finally:
        node.destroy_node()
        server.stop()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
