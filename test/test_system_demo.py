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
