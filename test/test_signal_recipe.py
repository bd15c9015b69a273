"""docs/architecture.md's recipe for a new signal, followed in a scratch copy of the package.

The copy gets one signal more on ``governor_status`` by the recipe's steps only: its
``Signal`` in ``topics.CONTRACT_TOPICS``, its field in ``records.GovernorOutput`` and in
``RunSeries``, its name in the topic's row of the README's and ``docs/nodes.md``'s topic
tables, the code that produces it (the governor's step) and the regenerated signal table of
``docs/nodes.md``.  The copy's tests of the signal table, the codecs, the bags, the governor
and the node-equals-simulator lockstep run then pass with the new signal carried end to end:
the codecs, the bag writer and reader, the simulator's series and the docs follow the table.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The recipe: (file, text to find, text that replaces it); each text occurs once.
RECIPE: list[tuple[str, str, str]] = [
    (  # 1. one Signal in its TopicSpec (older recordings lack it: optional)
        "hydro_press_control/topics.py",
        'optional=("stalled", "accepted_setpoint"),',
        'optional=("stalled", "accepted_setpoint", "horizon_steps"),',
    ),
    (
        "hydro_press_control/topics.py",
        '                "x_d the governor follows: the setpoint in force (topic or parameter), '
        'clamped",\n            ),\n',
        '                "x_d the governor follows: the setpoint in force (topic or parameter), '
        'clamped",\n            ),\n'
        '            Signal("horizon_steps", "-", "steps the prediction looked ahead", '
        'kind="count"),\n',
    ),
    (  # 2. the field of the record, last, with a default
        "hydro_press_control/records.py",
        "    accepted_setpoint: float = math.nan\n",
        "    accepted_setpoint: float = math.nan\n    horizon_steps: int = 0\n",
    ),
    (  # 3. the field of RunSeries
        "hydro_press_control/series.py",
        "    late_commands: int | None = None\n",
        "    horizon_steps: np.ndarray | None = None\n    late_commands: int | None = None\n",
    ),
    (  # 4. the topic's row of the README's and docs/nodes.md's topic tables names it
        "README.md",
        "`stalled`, `accepted_setpoint` [Pa] |",
        "`stalled`, `accepted_setpoint` [Pa], `horizon_steps` |",
    ),
    (
        "docs/nodes.md",
        "iterations, compute_time, stalled, accepted_setpoint`, frame_id = mode",
        "iterations, compute_time, stalled, accepted_setpoint, horizon_steps`, frame_id = mode",
    ),
    (  # 5. the code that produces it: the governor's step gives the value by its name
        "hydro_press_control/governor.py",
        '        "accepted_setpoint",\n    ),\n    "ReferenceGovernor.step",',
        '        "accepted_setpoint",\n        "horizon_steps",\n'
        '    ),\n    "ReferenceGovernor.step",',
    ),
    (
        "hydro_press_control/governor.py",
        "                x_d,\n            )\n        )\n",
        "                x_d,\n                self._gc.steps if predictive else 0,\n"
        "            )\n        )\n",
    ),
]

#: The copy's tests that the new signal must pass.
TESTS = [
    "test/test_signal_table.py",
    "test/test_node_messages.py",
    "test/test_bag_roundtrip.py",
    "test/test_core_governor.py",
    "test/test_node_lockstep.py",
]

#: After the tests: the signal is in a simulated run, a bag of it and the node codec.
END_TO_END = textwrap.dedent(
    """
    import tempfile
    from pathlib import Path

    from hydro_press_control.bag import read_run, write_run_bag
    from hydro_press_control.nodes import messages
    from hydro_press_control.profiles import load_profile
    from hydro_press_control.simulation import simulate
    from hydro_press_control import topics

    run = simulate(load_profile("mild"), mode="nominal")
    assert run.horizon_steps is not None and run.horizon_steps.min() > 0, run.horizon_steps
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "run"
        write_run_bag(run, bag)
        back = read_run(bag)
    assert (back.horizon_steps == run.horizon_steps).all()
    assert "horizon_steps" in topics.TOPIC_SPECS[topics.GOVERNOR_STATUS].joint_names
    assert messages.CODECS[topics.GOVERNOR_STATUS].names[-1] == "horizon_steps"
    print("horizon_steps", int(run.horizon_steps[0]))
    """
)


def _copy(dest: Path) -> None:
    ignore = shutil.ignore_patterns(
        ".venv", ".git", "__pycache__", "*.egg-info", ".mypy_cache", ".ruff_cache", "build"
    )
    for name in ("hydro_press_control", "test", "config", "docs"):
        shutil.copytree(ROOT / name, dest / name, ignore=ignore)
    for name in ("README.md", "pyproject.toml", "package.xml", "setup.py", "setup.cfg"):
        shutil.copy2(ROOT / name, dest / name)


def _run(args: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        args, cwd=cwd, env=env, capture_output=True, text=True, timeout=900, check=False
    )


def test_a_new_signal_is_one_table_entry_plus_the_code_that_produces_it(tmp_path: Path) -> None:
    copy = tmp_path / "pkg"
    _copy(copy)
    for relative, old, new in RECIPE:
        path = copy / relative
        text = path.read_text()
        assert text.count(old) == 1, f"{relative}: the recipe's anchor is gone: {old!r}"
        path.write_text(text.replace(old, new))
    env = {
        **os.environ,
        "PYTHONPATH": str(copy),
        "HYDRO_PRESS_CONFIG_DIR": str(copy / "config"),
        "NUMBA_CACHE_DIR": str(tmp_path / "numba"),
    }
    # 6. the docs' signal table, regenerated from the copy's table
    table = _run(
        [
            sys.executable,
            "-c",
            "from hydro_press_control import topics; "
            "print(topics.__file__); print(topics.signal_table_markdown(), end='')",
        ],
        copy,
        env,
    )
    assert table.returncode == 0, table.stderr
    where, generated = table.stdout.split("\n", 1)
    assert Path(where).is_relative_to(copy), where  # the copy, not the installed package
    docs = copy / "docs" / "nodes.md"
    text = docs.read_text()
    begin = text.index("| topic | joint / array |")
    end = text.index("<!-- end of signal table -->")
    docs.write_text(text[:begin] + generated + text[end:])

    tests = _run(
        [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *TESTS], copy, env
    )
    assert tests.returncode == 0, tests.stdout[-4000:] + tests.stderr[-2000:]
    run = _run([sys.executable, "-c", END_TO_END], copy, env)
    assert run.returncode == 0, run.stderr[-4000:]
    assert run.stdout.startswith("horizon_steps ")
