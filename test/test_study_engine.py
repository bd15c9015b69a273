"""hydro-press-study on Dask: determinism across workers, replay, failures, resume, --scheduler.

One small study (a 0.3 s profile, 12 runs, half of them failing on purpose) runs on local
clusters of one and two worker processes and on an in-process cluster reached by address.
"""

from __future__ import annotations

import dataclasses
import json
import shlex
from pathlib import Path
from typing import Any

import pytest
import yaml

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from hydro_press_control.cli import sim
from hydro_press_control.cli import study as study_cli
from hydro_press_control.study import engine, table
from hydro_press_control.study.outputs import write_outputs
from hydro_press_control.study.run import TIMING_COLUMNS, flatten_metrics
from hydro_press_control.study.spec import load_spec

PROFILE = """name: short
description: step 10 -> 40 bar, 0.3 s
initial: 1.0e+6
duration: 0.3
segments:
  - {at: 0.05, to: 4.0e+6}
"""

STUDY = {
    "name": "tiny",
    "samples": 3,
    "seed": 11,
    "profiles": ["short.yaml"],
    "governors": ["smooth", "none"],
    "noise_seeds": True,
    "uncertainty": {
        "press_plant.pump_flow_gain": {"relative": 0.2},
        "press_plant.pressure_noise_std": {"uniform": [0.0, 2.0e4]},
        # 0.05 m^2 > area_cap: every run of this grid value is rejected, and recorded
        "press_plant.area_rod": {"values": [0.019, 0.05]},
    },
}


def comparable(t: Any) -> dict[str, list]:
    """The table without its wall-clock columns."""
    return {k: v for k, v in table.columns(t).items() if k not in TIMING_COLUMNS}


@pytest.fixture(scope="module")
def study_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("study")
    (d / "short.yaml").write_text(PROFILE, encoding="utf-8")
    path = d / "tiny.yaml"
    path.write_text(yaml.safe_dump(STUDY), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def reference(study_file: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """The study on two worker processes, with its outputs."""
    out = tmp_path_factory.mktemp("two_workers")
    spec = load_spec(study_file)
    stats = engine.compute(spec, out, workers=2, batch_size=2)
    assert stats.workers == 2 and stats.runs_done == 12
    summary = write_outputs(spec, out, stats.to_dict())
    return out, summary


def test_outputs_and_failures_recorded(reference: tuple[Path, dict]) -> None:
    out, _summary = reference
    for name in ("runs.parquet", "runs.csv", "summary.json", "report.md", "figures/histograms.png"):
        assert (out / name).is_file(), name
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["runs"] == 12 and on_disk["failed"] == 6
    rows = table.columns(table.read_runs(out / "runs.parquet"))
    assert rows["run"] == list(range(12))
    failed = [i for i, s in enumerate(rows["status"]) if s == "failed"]
    assert [rows["press_plant.area_rod"][i] for i in failed] == [0.05] * 6
    assert all("area_rod" in rows["error"][i] for i in failed)
    assert {"violations.u_alpha.count", "iae_bar_s", "steps", "press_plant.noise_seed"} <= set(rows)
    for group in on_disk["groups"]:
        assert (group["runs"], group["completed"], group["failed"]) == (6, 3, 3)
        assert set(group["p_violation"]) == {"u_alpha", "du_alpha", "u_v", "du_v", "any"}
        assert set(group["p_stall"]) >= {"estimate", "ci95"}
        assert set(group["quantiles"]["rise_time_s"]) == {"p5", "p50", "p95", "p99"}
    smooth, none = on_disk["groups"]
    # no governor: the valve's demand jumps at the step; the sent command violates the rate
    # limit, or, where the controller's command guard keeps the rate limits, the guard cuts it
    if "commands_guarded.rate" in rows:
        assert set(none["p_guarded"]) == {"non_finite", "magnitude", "rate"}
        assert none["p_guarded"]["rate"]["estimate"] >= smooth["p_guarded"]["rate"]["estimate"]
    else:
        assert none["p_violation"]["du_v"]["estimate"] == 1.0
    assert len(on_disk["failures"]) == 6


def test_one_and_two_workers_give_identical_tables(
    study_file: Path, tmp_path: Path, reference: tuple[Path, dict]
) -> None:
    spec = load_spec(study_file)
    stats = engine.compute(spec, tmp_path, workers=1)
    assert stats.workers == 1
    one = table.merge_parts(tmp_path)
    two = table.read_runs(reference[0] / "runs.parquet")
    assert comparable(one) == comparable(two)


def test_worst_file_replays_to_the_same_metrics(
    reference: tuple[Path, dict],
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    out, summary = reference
    worst = next(w for w in summary["worst"] if w["governor"] == "smooth")
    text = (out / worst["file"]).read_text()
    assert text.startswith(
        "# hydro-press-study tiny: worst run 1 of profile short, governor smooth"
    )
    command = next(line for line in text.splitlines() if line.startswith("# replay: "))
    args = shlex.split(command.removeprefix("# replay: "))
    assert args[0] == "hydro-press-sim"
    monkeypatch.chdir(out)
    capsys.readouterr()
    assert sim.main(args[1:]) == 0
    replayed = flatten_metrics(json.loads(capsys.readouterr().out))
    rows = table.columns(table.read_runs(out / "runs.parquet"))
    i = rows["run"].index(worst["run"])
    for key, value in replayed.items():
        if key not in TIMING_COLUMNS:
            assert rows[key][i] == value, key


def test_resume_after_an_interrupted_study(
    study_file: Path, tmp_path: Path, reference: tuple[Path, dict]
) -> None:
    spec = load_spec(study_file)

    def stop_after_two_parts(path: Path, done: int) -> None:
        if done >= 4:
            raise KeyboardInterrupt

    with pytest.raises(engine.StudyInterrupted) as stopped:
        engine.compute(spec, tmp_path, workers=1, batch_size=2, on_part=stop_after_two_parts)
    assert stopped.value.done == 4 and stopped.value.total == 12
    kept = table.finished_runs(tmp_path)
    assert len(kept) == 4
    with pytest.raises(engine.StudyError, match="use --resume"):
        engine.compute(spec, tmp_path, workers=1)
    stats = engine.compute(spec, tmp_path, workers=1, resume=True)
    assert stats.runs_resumed == 4 and stats.runs_done == 8
    resumed = table.merge_parts(tmp_path)
    assert comparable(resumed) == comparable(table.read_runs(reference[0] / "runs.parquet"))
    other = dataclasses.replace(spec, seed=12)
    with pytest.raises(engine.StudyError, match="holds a different study"):
        engine.compute(other, tmp_path, resume=True)


def test_scheduler_address_of_an_existing_cluster(
    study_file: Path,
    tmp_path: Path,
    reference: tuple[Path, dict],
    capsys: pytest.CaptureFixture[str],
) -> None:
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        code = study_cli.main(
            [
                str(study_file),
                "--out",
                str(tmp_path / "o"),
                "--scheduler",
                cluster.scheduler_address,
                "--json",
                "--no-figures",
            ]
        )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    summary = json.loads(captured.out)
    assert summary["runs"] == 12 and summary["engine"]["workers"] == 1
    got = table.read_runs(tmp_path / "o" / "runs.parquet")
    assert comparable(got) == comparable(table.read_runs(reference[0] / "runs.parquet"))


def test_cli_refuses_workers_with_scheduler(
    study_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        study_cli.main([str(study_file), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    )
    assert "give one of them" in capsys.readouterr().err


def test_ctrl_c_keeps_the_finished_runs_and_exits_130(tmp_path: Path) -> None:
    """SIGINT to the command's process group, as a terminal's Ctrl-C sends it."""
    import os
    import signal
    import subprocess
    import sys
    import time

    study = tmp_path / "long.yaml"
    study.write_text(
        yaml.safe_dump({"samples": 400, "seed": 1, "profiles": ["mild"], "governors": ["smooth"]}),
        encoding="utf-8",
    )
    out = tmp_path / "out"
    command = [
        sys.executable,
        "-m",
        "hydro_press_control.cli.study",
        str(study),
        "--out",
        str(out),
        "--workers",
        "1",
        "--no-progress",
    ]
    proc = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 240.0
        while not table.part_files(out) and proc.poll() is None:
            assert time.monotonic() < deadline, "no batch finished in time"
            time.sleep(0.1)
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    kept = len(table.finished_runs(out))
    assert 0 < kept < 400
    assert f"interrupted: {kept} of 400 runs kept in {out}" in err
    assert "--resume" in err
