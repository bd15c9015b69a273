"""``hydro-press-demo`` end to end: node processes, recordings, analysis, figures."""

from __future__ import annotations

from hydro_press_control.cli import demo


def test_demo_runs_case_2_records_analyses_and_plots(tmp_path, capsys) -> None:
    out = tmp_path / "demo"
    assert demo.main(["--modes", "smooth,lowpass", "--output", str(out), "--timeout", "120"]) == 0
    printed = capsys.readouterr().out
    table = printed[printed.index("governor  rise"):]
    rows = {line.split()[0]: line.split() for line in table.splitlines()[2:4]}
    assert set(rows) == {"smooth", "lowpass"}
    # words: governor rise overshoot % IAE u_alpha du_alpha (ratio) u_v du_v (ratio) plateaus
    smooth, lowpass = rows["smooth"], rows["lowpass"]
    assert [smooth[i] for i in (5, 6, 8, 9)] == ["0"] * 4  # smooth RG: no violation at all
    # the low-pass baseline demands more than the pump's rate limit; the command guard sends none
    assert int(lowpass[6]) == 0
    for mode in ("smooth", "lowpass"):
        assert (out / "bags" / f"violent_{mode}" / "metadata.yaml").is_file()
        assert (out / "logs" / f"violent_{mode}" / "press_plant.log").is_file()
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figures, "no figures written"
    assert "3001 steps of 1 ms" in printed


def test_demo_refuses_an_unknown_mode(capsys) -> None:
    assert demo.main(["--modes", "smooth,fast"]) == 2
    assert "unknown mode(s) fast" in capsys.readouterr().err
