"""``hydro-press-foxglove``: a real WebSocket client subscribes to the live stack and decodes.

The Foxglove WebSocket protocol as a client speaks it (``foxglove.sdk.v1``): the server
advertises a channel per served topic with its ``ros2msg`` schema; the client subscribes to
``/pressure`` and ``/governor_status`` and decodes the binary message frames (opcode 1,
subscription id, log time, CDR payload) with the ROS 2 Jazzy type store.
"""

from __future__ import annotations

import asyncio
import json
import struct
import threading
import time
from typing import Any

import numpy as np
import pytest

from hydro_press_control import topics
from hydro_press_control.bag.typestore import deserialize
from hydro_press_control.nodes.in_process import start_system

foxglove = pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

from hydro_press_control.nodes.foxglove_bridge import (  # noqa: E402
    FoxgloveBridge,
    bridged_topics,
    start_server,
)

WANTED = ("/pressure", "/governor_status")


def client(port: int, received: dict[str, list[Any]], done: threading.Event) -> None:
    """Subscribe to WANTED and decode 5 messages of each (runs in its own thread and loop)."""

    async def run() -> None:
        url = f"ws://127.0.0.1:{port}"
        async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"]) as ws:
            channels: dict[int, dict[str, Any]] = {}
            subscribed: dict[int, dict[str, Any]] = {}
            while not done.is_set():
                frame = await asyncio.wait_for(ws.recv(), timeout=120.0)
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message.get("op") == "advertise":
                        for channel in message["channels"]:
                            channels[channel["id"]] = channel
                        wanted = [c for c in channels.values() if c["topic"] in WANTED]
                        request = []
                        for channel in wanted:
                            sub_id = len(subscribed) + 1
                            subscribed[sub_id] = channel
                            request.append({"id": sub_id, "channelId": channel["id"]})
                        if request:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": request}))
                    continue
                opcode, sub_id, _log_time = struct.unpack_from("<BIQ", frame)
                assert opcode == 1
                channel = subscribed[sub_id]
                msg = deserialize(bytes(frame[13:]), channel["schemaName"])
                received.setdefault(channel["topic"], []).append((channel, msg))
                if all(len(received.get(t, [])) >= 5 for t in WANTED):
                    done.set()

    asyncio.run(run())


def test_a_websocket_client_gets_the_live_stacks_topics_decoded(ros_context) -> None:
    server = start_server("127.0.0.1", 0)
    bridge = FoxgloveBridge(context=ros_context)
    system = start_system(ros_context, case="mild", extra=[bridge])
    received: dict[str, list[Any]] = {}
    done = threading.Event()
    errors: list[BaseException] = []

    def guarded() -> None:
        try:
            client(server.port, received, done)
        except BaseException as err:  # reported by the test below
            errors.append(err)
            done.set()

    thread = threading.Thread(target=guarded, daemon=True)
    thread.start()
    try:
        assert system.spin_until(done.is_set, 180.0), f"received {list(received)}"
        thread.join(timeout=30.0)
        assert not errors, errors
        channel, pressure = received["/pressure"][-1]
        assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg"
        assert channel["schemaName"] == topics.FLUID_PRESSURE
        assert 0.9e6 < pressure.fluid_pressure < 3.5e6  # the mild case: 10 -> 30 bar
        _channel, status = received["/governor_status"][-1]
        assert list(status.name) == list(topics.GOVERNOR_STATUS_NAMES)
        assert status.header.frame_id == "smooth"
        assert bridge.forwarded["/pressure"] >= 5
    finally:
        done.set()
        system.destroy()
        server.stop()


def test_the_bridge_serves_the_contract_and_diagnostics_in_the_namespace() -> None:
    served = bridged_topics("press1")
    assert served["/press1/pressure"] == topics.FLUID_PRESSURE
    assert served["/press1/clock"] == topics.CLOCK
    assert served["/diagnostics"] == "diagnostic_msgs/msg/DiagnosticArray"
    assert len(served) == len(topics.CONTRACT_TOPICS) + 1


# ---------------------------------------------------------------- the installed layouts


def _joint(topic: str, index: int) -> str:
    return topics.TOPIC_SPECS[topic].joint_names[index]


def test_the_foxglove_layout_plots_topics_the_bridge_serves_at_the_right_joints() -> None:
    import re

    from hydro_press_control.parameters import config_dir

    layout = json.loads((config_dir() / "foxglove" / "press.json").read_text())
    served = bridged_topics("")
    expected_joint = {
        "u_alpha": "swashplate",
        "alpha": "swashplate",
        "u_v": "valve",
        "alpha_k": "alpha",
        "hold_infeasible": "hold_infeasible",
        "stalled": "stalled",
        "accepted setpoint": "accepted_setpoint",
    }
    checked = 0
    for panel in layout["configById"].values():
        for path in panel.get("paths", []):
            topic, _, field = path["value"].partition(".")
            assert topic in served, path
            match = re.fullmatch(r"position\[(\d+)\]", field)
            if match:
                assert _joint(topic.lstrip("/"), int(match[1])) == expected_joint[path["label"]]
                checked += 1
    assert checked == 7
    assert layout["configById"]["DiagnosticSummary!health"]["topicToRender"] == "/diagnostics"


def test_the_plotjuggler_layout_names_joints_and_fields_of_the_contract() -> None:
    import xml.etree.ElementTree as ET

    from hydro_press_control.parameters import config_dir

    root = ET.parse(config_dir() / "plotjuggler" / "press.xml").getroot()
    curves = [curve.get("name") or "" for curve in root.iter("curve")]
    assert len(curves) == 10
    for name in curves:
        _, topic, *rest = name.split("/")
        spec = topics.TOPIC_SPECS[topic]
        if spec.msgtype == topics.JOINT_STATE:
            joint, array = rest
            assert joint in spec.joint_names and array == "position", name
        else:
            assert rest == ["fluid_pressure"], name


# ---------------------------------------------------------------- hydro-press-live-view


def test_the_live_view_parses_every_panel_of_the_installed_layout() -> None:
    from hydro_press_control.cli import live_view
    from hydro_press_control.parameters import config_dir

    layout = live_view.load_layout(config_dir() / "foxglove" / "press.json")
    assert [panel.key for panel in layout.plots] == [
        "Plot!pressure",
        "Plot!pump",
        "Plot!valve",
        "Plot!governor",
    ]
    assert sum(len(panel.paths) for panel in layout.plots) == 10
    assert set(layout.topics) <= set(bridged_topics(""))
    assert layout.diagnostics_topic == "/diagnostics"
    assert layout.plots[1].y_range == (-0.1, 0.1)


def test_the_live_view_refuses_what_it_cannot_draw(tmp_path, capsys) -> None:
    from hydro_press_control.cli import live_view

    with pytest.raises(live_view.LiveViewError, match=r"'/pressure\{x==1\}'"):
        live_view.parse_path("/pressure{x==1}")
    bad = tmp_path / "bad.json"
    bad.write_text('{"configById": {"RawMessages!a": {}}}', encoding="utf-8")
    with pytest.raises(live_view.LiveViewError, match="no Plot panel"):
        live_view.load_layout(bad)
    # nobody serves on this port: a clear error and exit 2, no figure
    out = tmp_path / "live.png"
    assert live_view.main(["--url", "ws://127.0.0.1:9", "--seconds", "1", "--out", str(out)]) == 2
    assert "cannot connect to ws://127.0.0.1:9" in capsys.readouterr().err
    assert not out.exists()


def test_the_live_view_draws_the_layout_from_a_live_stack(ros_context, tmp_path) -> None:
    from hydro_press_control.cli import live_view
    from hydro_press_control.parameters import config_dir

    layout = live_view.load_layout(config_dir() / "foxglove" / "press.json")
    server = start_server("127.0.0.1", 0)
    bridge = FoxgloveBridge(context=ros_context, max_rate=50.0)
    system = start_system(ros_context, case="mild", extra=[bridge])
    result: dict[str, Any] = {}
    counted = ["/pressure", "/actuator_command", "/governor_status"]

    def run() -> None:
        try:
            url = f"ws://127.0.0.1:{server.port}"
            result["received"] = live_view.collect(
                url, layout.topics, 180.0, enough=20, counted=counted
            )
        except BaseException as err:  # reported by the test below
            result["error"] = err

    thread = threading.Thread(target=run, daemon=True)
    started = time.monotonic()
    thread.start()
    try:
        assert system.spin_until(lambda: not thread.is_alive(), 200.0)
        elapsed = time.monotonic() - started
        assert "error" not in result, result.get("error")
        received = result["received"]
        assert all(received.count(t) >= 20 for t in counted)
        figure = live_view.draw(layout, received, "mild")
        axes = figure.axes
        assert len(axes) == len(layout.plots) + 1  # the plots, then the diagnostics
        pressure = {line.get_label().split(" (")[0]: line for line in axes[0].get_lines()}
        assert set(pressure) == {"P1", "setpoint x_d", "reference x_d^rev", "accepted setpoint"}
        p1 = np.asarray(pressure["P1"].get_ydata())
        assert len(p1) >= 20 and np.all((0.9e6 < p1) & (p1 < 3.5e6))  # mild: 10 -> 30 bar
        assert axes[1].get_ylim() == (-0.1, 0.1)
        # the bridge forwarded at most 50 per second of its clock and thinned the rest
        assert bridge.thinned["/pressure"] > 0
        assert 20 <= bridge.forwarded["/pressure"] <= 50.0 * elapsed + 1
        figure.savefig(tmp_path / "live.png")
        assert (tmp_path / "live.png").stat().st_size > 10_000
    finally:
        system.destroy()
        server.stop()
