"""``hydro-press-demo`` end to end: node processes, recordings, analysis, figures."""

from __future__ import annotations

from hydro_press_control.cli import demo


def test_demo_runs_case_2_records_analyses_and_plots(tmp_path, capsys, ros_domain_id) -> None:
    out = tmp_path / "demo"
    # ROS_DOMAIN_ID (the test's own domain) is honoured; --ros-args go to every node
    assert (
        demo.main(
            [
                "--modes",
                "smooth",
                "--paper-modes",
                "lowpass",
                "--output",
                str(out),
                "--timeout",
                "120",
                "--ros-args",
                "--log-level",
                "warn",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert f"on ROS domain {ros_domain_id} " in printed
    table = printed[printed.index("run             rise") :]
    rows = {line.split()[0]: line.split() for line in table.splitlines()[2:4]}
    assert set(rows) == {"default/smooth", "paper/lowpass"}
    # words: run rise overshoot % IAE u_alpha du_alpha (ratio) u_v du_v (ratio) plateaus
    smooth, lowpass = rows["default/smooth"], rows["paper/lowpass"]
    assert [smooth[i] for i in (5, 6, 8, 9)] == ["0"] * 4  # the default: no violation at all
    assert float(smooth[1]) < 0.25  # and a fast rise
    assert int(lowpass[6]) > 100  # the paper's low-pass baseline violates the pump rate limit
    for run in ("default_smooth", "paper_lowpass"):
        assert (out / "bags" / f"violent_{run}" / "metadata.yaml").is_file()
        for log in (out / "logs" / f"violent_{run}").glob("*.log"):
            text = log.read_text()
            assert "[INFO]" not in text, (log, text)  # --log-level warn reached the node
            assert "[FATAL]" not in text and "Traceback" not in text, (log, text)
        assert (out / "logs" / f"violent_{run}" / "press_plant.log").is_file()
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figures, "no figures written"
    assert "3001 steps of 1 ms" in printed


def test_demo_refuses_an_invalid_ros_domain_id(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "press1")
    assert demo.main(["--modes", "smooth", "--output", str(tmp_path / "demo")]) == 2
    assert "ROS_DOMAIN_ID='press1' is not a domain id" in capsys.readouterr().err


def test_demo_refuses_an_unknown_mode(capsys) -> None:
    assert demo.main(["--modes", "smooth,fast"]) == 2
    assert "unknown mode(s) fast" in capsys.readouterr().err


def _children(pid: int) -> set[int]:
    """The live child processes of ``pid`` (from /proc)."""
    from pathlib import Path

    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.add(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    from pathlib import Path

    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_sigterm_stops_the_demo_and_its_nodes(tmp_path, ros_domain_id) -> None:
    import os
    import signal
    import subprocess
    import sys
    import time

    command = [sys.executable, "-m", "hydro_press_control.cli.demo", "--modes", "smooth"]
    command += ["--paper-modes", "", "--timing", "realtime", "--output", str(tmp_path / "d")]
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id))
    demo_process = subprocess.Popen(
        command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    try:
        deadline = time.monotonic() + 120.0
        children: set[int] = set()
        while len(children) < 3 and time.monotonic() < deadline:  # recorder, controller, ...
            children = _children(demo_process.pid)
            time.sleep(0.1)
        assert len(children) >= 3, "the demo started no nodes"
        demo_process.send_signal(signal.SIGTERM)
        out, _ = demo_process.communicate(timeout=90.0)
        assert demo_process.returncode == 143, out
        assert not [pid for pid in children if _alive(pid)], "nodes left running"
    finally:
        if demo_process.poll() is None:
            demo_process.kill()
            demo_process.wait()
