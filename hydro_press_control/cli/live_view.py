"""``hydro-press-live-view``: draw what the Foxglove layout shows, from a live server.

A Foxglove WebSocket client (protocol ``foxglove.sdk.v1``, the ``websockets`` package) connects
to a running ``hydro-press-foxglove``, subscribes to every topic the layout's panels read,
decodes the CDR messages with the ROS 2 Jazzy type store, and after ``--seconds`` draws the
layout's Plot panels (their titles, message paths, labels and y ranges, against the messages'
header stamps; each sample held until the next, so a setpoint published on change shows as the
step it is) and its diagnostics summary into one PNG.  It is the layout as a figure, made
from the same protocol and the same layout file Foxglove reads, for a machine without a
display (documentation, CI, a remote press)::

    hydro-press-foxglove &                      # the live server (the stack running beside it)
    hydro-press-live-view --seconds 4 --out live_view.png
        [--url ws://127.0.0.1:8765] [--layout config/foxglove/press.json]

Exit status: 0 with the figure written, 1 when no panel received a message in time, 2 on bad
arguments, an unreadable layout or a server that cannot be reached.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import re
import struct
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

PROGRAM = "hydro-press-live-view"
SUBPROTOCOL = "foxglove.sdk.v1"
#: Binary opcode of a message data frame: opcode u8, subscription id u32, log time u64, payload.
MESSAGE_DATA = 1
_HEADER = struct.Struct("<BIQ")
#: A Foxglove message path as this package's layouts write them: /topic.field[.field][index].
_PATH = re.compile(
    r"^(?P<topic>/[A-Za-z0-9_/]+?)\.(?P<fields>[A-Za-z_][A-Za-z0-9_.]*)(\[(?P<index>\d+)\])?$"
)
DIAGNOSTIC_LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


class LiveViewError(RuntimeError):
    """The layout cannot be read, or the server cannot be reached."""


@dataclass(frozen=True)
class MessagePath:
    """One series of a Plot panel: ``topic`` and the attribute chain to a number."""

    text: str
    topic: str
    fields: tuple[str, ...]
    index: int | None
    label: str

    def value(self, message: Any) -> float:
        """The number this path selects in ``message`` (NaN where the message lacks it)."""
        value = message
        for name in self.fields:
            value = getattr(value, name)
        if self.index is not None:
            if self.index >= len(value):
                return float("nan")
            value = value[self.index]
        return float(value)


@dataclass(frozen=True)
class PlotPanel:
    """A Foxglove Plot panel: title, series and the y range it fixes (if any)."""

    key: str
    title: str
    paths: tuple[MessagePath, ...]
    y_range: tuple[float | None, float | None]


@dataclass
class Layout:
    """The panels of a Foxglove layout this tool draws."""

    plots: list[PlotPanel]
    diagnostics_topic: str | None

    @property
    def topics(self) -> list[str]:
        """Every topic a panel reads, in the layout's order."""
        wanted = [p.topic for panel in self.plots for p in panel.paths]
        if self.diagnostics_topic:
            wanted.append(self.diagnostics_topic)
        return list(dict.fromkeys(wanted))


def parse_path(text: str, label: str = "") -> MessagePath:
    """A layout's message path, e.g. ``/actuator_command.position[0]``.

    Raises
    ------
    LiveViewError
        For a path outside the subset this package's layouts use (named in the message).
    """
    match = _PATH.match(text)
    if match is None:
        raise LiveViewError(
            f"message path {text!r}: expected /topic.field[.field][index] (filters and "
            "slices are not drawn by this tool)"
        )
    index = match.group("index")
    return MessagePath(
        text=text,
        topic=match.group("topic"),
        fields=tuple(match.group("fields").split(".")),
        index=None if index is None else int(index),
        label=label or text,
    )


def load_layout(path: str | Path) -> Layout:
    """The Plot panels and the diagnostics topic of a Foxglove layout file."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        config = data["configById"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise LiveViewError(f"layout {path}: not a Foxglove layout ({err})") from err
    plots: list[PlotPanel] = []
    diagnostics: str | None = None
    for key, panel in config.items():
        if key.startswith("Plot!"):
            paths = tuple(
                parse_path(str(p["value"]), str(p.get("label") or ""))
                for p in panel.get("paths", [])
                if p.get("enabled", True)
            )
            y_range = (panel.get("minYValue"), panel.get("maxYValue"))
            plots.append(PlotPanel(key, str(panel.get("title") or key), paths, y_range))
        elif key.startswith("DiagnosticSummary!"):
            diagnostics = str(panel.get("topicToRender") or "/diagnostics")
    if not plots:
        raise LiveViewError(f"layout {path}: no Plot panel")
    return Layout(plots, diagnostics)


@dataclass
class Received:
    """What the client decoded: per topic, (header stamp [s], message) in arrival order."""

    messages: dict[str, list[tuple[float, Any]]] = field(default_factory=dict)
    advertised: dict[str, str] = field(default_factory=dict)

    def count(self, topic: str) -> int:
        """Messages decoded on ``topic``."""
        return len(self.messages.get(topic, []))


def _stamp(message: Any) -> float:
    header = getattr(message, "header", None)
    if header is None:
        return float("nan")
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


async def _collect(
    url: str,
    topics: Sequence[str],
    seconds: float,
    connect_timeout: float,
    enough: int,
    counted: Sequence[str],
) -> Received:
    import websockets
    from websockets.typing import Subprotocol

    from hydro_press_control.bag.typestore import deserialize

    received = Received()
    try:
        socket = await asyncio.wait_for(
            websockets.connect(url, subprotocols=[Subprotocol(SUBPROTOCOL)]),
            timeout=connect_timeout,
        )
    except (OSError, TimeoutError, websockets.exceptions.WebSocketException) as err:
        raise LiveViewError(f"cannot connect to {url}: {err}") from err
    subscribed: dict[int, tuple[str, str]] = {}
    deadline = time.monotonic() + seconds
    async with socket:
        while (left := deadline - time.monotonic()) > 0:
            try:
                frame = await asyncio.wait_for(socket.recv(), timeout=left)
            except TimeoutError:
                break
            if isinstance(frame, str):
                message = json.loads(frame)
                if message.get("op") != "advertise":
                    continue
                request = []
                for channel in message["channels"]:
                    topic = channel["topic"]
                    received.advertised[topic] = channel["schemaName"]
                    if topic in topics and all(t != topic for t, _ in subscribed.values()):
                        sub_id = len(subscribed) + 1
                        subscribed[sub_id] = (topic, channel["schemaName"])
                        request.append({"id": sub_id, "channelId": channel["id"]})
                if request:
                    await socket.send(json.dumps({"op": "subscribe", "subscriptions": request}))
                continue
            opcode, sub_id, _log_time = _HEADER.unpack_from(frame)
            if opcode != MESSAGE_DATA or sub_id not in subscribed:
                continue
            topic, schema = subscribed[sub_id]
            decoded = deserialize(bytes(frame[_HEADER.size :]), schema)
            received.messages.setdefault(topic, []).append((_stamp(decoded), decoded))
            if enough and all(received.count(t) >= enough for t in counted):
                break
    return received


def collect(
    url: str,
    topics: Sequence[str],
    seconds: float,
    connect_timeout: float = 10.0,
    enough: int = 0,
    counted: Sequence[str] | None = None,
) -> Received:
    """Subscribe to ``topics`` on the Foxglove server at ``url`` and decode what arrives.

    For ``seconds``, or until each of ``counted`` (default: ``topics``) has ``enough``
    messages (0: no such limit).
    """
    counted = list(topics if counted is None else counted)
    return asyncio.run(_collect(url, topics, seconds, connect_timeout, enough, counted))


def _diagnostics_lines(received: Received, topic: str | None) -> list[str]:
    """The newest level and message of every status (the DiagnosticSummary panel's content)."""
    if topic is None:
        return []
    newest: dict[str, tuple[int, str]] = {}
    for _stamp_s, array in received.messages.get(topic, []):
        for status in array.status:
            level = (
                status.level
                if isinstance(status.level, int)
                else int.from_bytes(status.level, "little")
            )
            newest[str(status.name)] = (level, str(status.message))
    return [
        f"{DIAGNOSTIC_LEVELS.get(level, str(level)):5s} {name}: {text}"
        for name, (level, text) in sorted(newest.items(), key=lambda item: (-item[1][0], item[0]))
    ]


def draw(layout: Layout, received: Received, title: str = "") -> Any:
    """The figure: one axis per Plot panel (time from the first stamp), then the diagnostics."""
    import textwrap

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    diagnostics = _diagnostics_lines(received, layout.diagnostics_topic)
    rows = len(layout.plots) + (1 if layout.diagnostics_topic else 0)
    figure = Figure(figsize=(9.0, 2.1 * rows + 0.5), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(rows, 1, squeeze=False)[:, 0]
    plotted = {p.topic for panel in layout.plots for p in panel.paths}
    stamps = [s for t in plotted for s, _ in received.messages.get(t, []) if s == s]
    origin = min(stamps) if stamps else 0.0
    end = max(stamps) - origin if stamps else 0.0
    for axis, panel in zip(axes, layout.plots, strict=False):
        for index, path in enumerate(panel.paths):
            samples = received.messages.get(path.topic, [])
            t = [s - origin for s, _ in samples]
            y = [path.value(m) for _, m in samples]
            if t and t[-1] < end:  # a topic published on change (the setpoint) holds its value
                t, y = [*t, end], [*y, y[-1]]
            axis.plot(
                t,
                y,
                drawstyle="steps-post",
                linestyle=("-", "-.", ":", "--")[index % 4],
                linewidth=1.4 if index == 0 else 1.0,
                label=f"{path.label} ({len(samples)})",
            )
        low, high = panel.y_range
        if low is not None or high is not None:
            axis.set_ylim(low, high)
        axis.set_title(panel.title, fontsize="small", loc="left")
        axis.legend(
            loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize="x-small"
        )
        axis.grid(True, linewidth=0.3)
    axes[len(layout.plots) - 1].set_xlabel("header stamp [s] from the first message received")
    if layout.diagnostics_topic:
        axis = axes[-1]
        axis.set_axis_off()
        axis.set_title(
            f"{layout.diagnostics_topic} (newest of each status)", fontsize="small", loc="left"
        )
        text = "\n".join(diagnostics[:12]) or "no diagnostics received"
        axis.text(
            0.0,
            1.0,
            text,
            va="top",
            ha="left",
            family="monospace",
            fontsize="x-small",
            transform=axis.transAxes,
        )
    if title:
        figure.suptitle("\n".join(textwrap.wrap(title, 100)), fontsize="medium")
    return figure


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    parser = argparse.ArgumentParser(
        prog=PROGRAM,
        description="Draw the Foxglove layout's panels from a live hydro-press-foxglove server.",
    )
    parser.add_argument("--url", default="ws://127.0.0.1:8765", help="the server's WebSocket URL")
    parser.add_argument(
        "--layout",
        default=None,
        help="Foxglove layout (default: the package's config/foxglove/press.json)",
    )
    parser.add_argument("--seconds", type=float, default=4.0, help="how long to collect [s]")
    parser.add_argument(
        "--messages",
        type=int,
        default=0,
        help="stop earlier, once every plotted topic has this many messages (default 0: off)",
    )
    parser.add_argument("--out", default="live_view.png", help="the PNG to write")
    parser.add_argument(
        "--title", default="", help="the figure's title (default: the URL and layout)"
    )
    return parser


def main(args: Sequence[str] | None = None) -> int:
    """Collect for ``--seconds`` and draw; see the module's docstring for the exit status."""
    options = build_parser().parse_args(args)
    if not options.seconds > 0:
        print(f"{PROGRAM}: error: --seconds must be > 0 (got {options.seconds})", file=sys.stderr)
        return 2
    if options.layout is None:
        from hydro_press_control.parameters import config_dir

        options.layout = str(config_dir() / "foxglove" / "press.json")
    try:
        layout = load_layout(options.layout)
        plotted = list(dict.fromkeys(p.topic for panel in layout.plots for p in panel.paths))
        # the setpoint is published on change: waiting for N of it would wait for N changes
        counted = [t for t in plotted if not t.endswith("_setpoint")]
        received = collect(
            options.url, layout.topics, options.seconds, enough=options.messages, counted=counted
        )
    except LiveViewError as err:
        print(f"{PROGRAM}: error: {err}", file=sys.stderr)
        return 2
    counts = {topic: received.count(topic) for topic in layout.topics}
    for topic, n in counts.items():
        print(f"{topic:28s} {n:7d} message(s)")
    title = options.title or f"{Path(options.layout).name} from {options.url}"
    figure = draw(layout, received, title)
    figure.savefig(options.out, dpi=110)
    print(f"{PROGRAM}: wrote {options.out}")
    if not any(counts[p.topic] for panel in layout.plots for p in panel.paths):
        print(
            f"{PROGRAM}: error: no panel received a message in {options.seconds} s", file=sys.stderr
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
