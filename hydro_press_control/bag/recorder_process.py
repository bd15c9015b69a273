"""Running ``bag_recorder`` as a child process: for demos and end-to-end tests.

A typical end-to-end comparison of the nodes with the offline simulator::

    with RecorderProcess(tmp_path / "run") as recorder:
        recorder.wait_until_subscribed(probe_node, ["/pressure", "/actuator_command"])
        ...  # start the nodes in lockstep, wait until the profile has ended
    recorded = read_run(recorder.output)          # stopped with SIGINT, bag closed
    offline = simulate(profile, plant, controller, governor)
    differences = compare_series(offline, recorded)

The child runs ``python -m hydro_press_control.nodes.bag_recorder`` with the environment of the
caller (``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE`` included) and this checkout on
``PYTHONPATH``.  This module imports no rclpy; :meth:`RecorderProcess.wait_until_subscribed`
takes any rclpy node of the caller to watch the graph.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from hydro_press_control.bag.errors import BagError

_PACKAGE_ROOT = Path(__file__).resolve().parents[2]


class RecorderProcessError(BagError):
    """The recorder process failed to start, to subscribe or to stop cleanly."""


class RecorderProcess:
    """A ``bag_recorder`` child process writing the bag ``output``.

    Parameters
    ----------
    output : path-like
        Bag directory to create (must not exist).
    topics : sequence of str, optional
        Topics to record (default: the contract's and the effective parameters).
    storage : {"mcap", "sqlite3"}
        Storage plugin.
    ros_args : sequence of str
        Further ``--ros-args`` arguments (e.g. ``["-r", "__ns:=/press1"]``).
    log_path : path-like, optional
        File that receives the recorder's stdout and stderr (default: ``output`` + ``.log``).
    """

    def __init__(
        self,
        output: str | os.PathLike[str],
        topics: Sequence[str] | None = None,
        storage: str = "mcap",
        ros_args: Sequence[str] = (),
        log_path: str | os.PathLike[str] | None = None,
    ) -> None:
        self.output = Path(output)
        self.log_path = Path(log_path) if log_path else self.output.with_suffix(".log")
        args = ["-p", f"output:={self.output}", "-p", f"storage:={storage}"]
        if topics:
            args += ["-p", f"topics:=[{','.join(topics)}]"]
        self.command = [
            sys.executable,
            "-m",
            "hydro_press_control.nodes.bag_recorder",
            "--ros-args",
            *args,
            *ros_args,
        ]
        self._process: subprocess.Popen[bytes] | None = None
        self._log: Any = None

    @property
    def pid(self) -> int | None:
        """The child's process id (None before :meth:`start`)."""
        return self._process.pid if self._process else None

    def start(self) -> RecorderProcess:
        """Start the child process."""
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(_PACKAGE_ROOT), env.get("PYTHONPATH", "")) if p
        )
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = self.log_path.open("wb")
        self._process = subprocess.Popen(
            self.command, stdout=self._log, stderr=subprocess.STDOUT, env=env
        )
        return self

    def log(self) -> str:
        """The recorder's output so far."""
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def wait_until_subscribed(
        self, node: Any, topics: Sequence[str], timeout: float = 120.0
    ) -> None:
        """Wait until the recorder subscribes to every topic of ``topics`` (absolute names).

        ``node`` is any rclpy node of the caller (only ``get_subscriptions_info_by_topic`` is
        used).

        Raises
        ------
        RecorderProcessError
            If the recorder exits or does not subscribe within ``timeout`` seconds.
        """
        deadline = time.monotonic() + timeout
        missing = list(topics)
        while missing:
            if self._process is None or self._process.poll() is not None:
                raise RecorderProcessError(f"bag_recorder exited before subscribing:\n{self.log()}")
            missing = [
                t
                for t in topics
                if not any(
                    info.node_name == "bag_recorder"
                    for info in node.get_subscriptions_info_by_topic(t)
                )
            ]
            if missing and time.monotonic() > deadline:
                raise RecorderProcessError(
                    f"bag_recorder did not subscribe to {', '.join(missing)} within "
                    f"{timeout} s:\n{self.log()}"
                )
            if missing:
                time.sleep(0.05)

    def wait(self, timeout: float = 120.0) -> int:
        """Wait for a recorder that stops by itself (error, ``stop_after_s``, ``max_messages``).

        Raises
        ------
        RecorderProcessError
            If it is still running after ``timeout`` seconds (it is then stopped with SIGINT).
        """
        if self._process is None:
            raise RecorderProcessError("bag_recorder was not started")
        try:
            self._process.wait(timeout=timeout)
        except subprocess.TimeoutExpired as err:
            self.stop()
            raise RecorderProcessError(
                f"bag_recorder still ran after {timeout} s:\n{self.log()}"
            ) from err
        return self.stop()

    def pause(self) -> None:
        """Freeze the recorder (SIGSTOP), as a heavily loaded machine would deschedule it."""
        self._signal(signal.SIGSTOP)

    def resume(self) -> None:
        """Let a paused recorder run on (SIGCONT)."""
        self._signal(signal.SIGCONT)

    def _signal(self, sig: int) -> None:
        if self._process is None or self._process.poll() is not None:
            raise RecorderProcessError(f"bag_recorder is not running; cannot send signal {sig}")
        self._process.send_signal(sig)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 30.0) -> int:
        """Send ``sig`` (SIGINT: Ctrl-C), wait for the exit and return the exit status.

        Raises
        ------
        RecorderProcessError
            If the recorder does not exit within ``timeout`` seconds (it is killed then).
        """
        if self._process is None:
            raise RecorderProcessError("bag_recorder was not started")
        if self._process.poll() is None:
            self._process.send_signal(sig)
        try:
            status = self._process.wait(timeout=timeout)
        except subprocess.TimeoutExpired as err:
            self._process.kill()
            self._process.wait()
            raise RecorderProcessError(
                f"bag_recorder did not exit within {timeout} s of signal {sig}:\n{self.log()}"
            ) from err
        finally:
            if self._log is not None:
                self._log.close()
                self._log = None
        return status

    def __enter__(self) -> RecorderProcess:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if self._process is not None and self._process.returncode is None:
            self.stop()
