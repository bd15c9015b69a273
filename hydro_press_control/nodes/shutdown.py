"""How a node process stops on SIGINT and SIGTERM: quickly, with status 0 and no traceback.

Three phases (no rclpy here; :func:`hydro_press_control.nodes.spinning.run_node` and the
recorder's ``main`` use it):

1. **Starting** (imports, numba's kernels, ``rclpy.init``, the node's constructor): a signal
   ends the process at once with status 0 (:func:`stop_quietly_while_starting`, installed when
   ``hydro_press_control.nodes`` is imported by a node executable): nothing is open yet that
   needs closing.  Python's default would raise ``KeyboardInterrupt`` in the middle of an
   import and print its traceback.
2. **Running**: rclpy is initialised *without* its signal handlers; :func:`on_signal` installs
   a handler that only asks the executor to stop (see ``lockstep.StopRequest``).  rclpy's own
   handler would shut the context down at once, under the feet of whatever callback runs: its
   next ``publish`` raises ("publisher's context is invalid"), logged by the executor as
   ``[FATAL] Exception in 'subscriptions' callback``, and every later log line fails to reach
   rosout.  Stopping the executor first, then destroying the node, then shutting rclpy down
   keeps every step valid.
3. **Stopped**: after the node is destroyed and rclpy is shut down (everything written, the
   bag closed), :func:`exit_now` ends the process without the interpreter's teardown, which
   takes seconds on a loaded machine (numba's LLVM, the middleware's threads, garbage
   collection of every module) and has nothing left to do.
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path

#: The node executables of the package (``setup.py`` console scripts, ``python -m`` modules).
NODE_EXECUTABLES = frozenset(
    {"press_plant", "pressure_controller", "reference_governor", "pressure_profile", "bag_recorder"}
)
_MODULE_PREFIX = "hydro_press_control.nodes."
_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: The signal on which a node process prints every thread's stack (standard error).
STACKS_SIGNAL = signal.SIGUSR1


def is_node_process() -> bool:
    """Whether this process runs one of the node executables (not a test, not a library use).

    True for the console scripts (``press_plant``, ``ros2 run``'s ``lib/<pkg>/press_plant``)
    and for ``python -m hydro_press_control.nodes.<node>``.
    """
    argv = list(getattr(sys, "orig_argv", None) or sys.argv or [])
    for i, arg in enumerate(argv):
        if arg == "-m" and i + 1 < len(argv):
            module = argv[i + 1]
            return module.startswith(_MODULE_PREFIX) and (
                module.removeprefix(_MODULE_PREFIX) in NODE_EXECUTABLES
            )
    return bool(sys.argv) and Path(sys.argv[0] or "").name in NODE_EXECUTABLES


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()


def _exit_at_once(signum: int, frame: object) -> None:
    """Signal handler while starting: nothing is open yet that needs closing."""
    _flush()
    os._exit(0)


def stop_quietly_while_starting() -> None:
    """In a node process: SIGINT or SIGTERM before ``rclpy.init`` ends it with status 0.

    Also, ``kill -USR1 <pid>`` then prints the stack of every thread of the node to its
    standard error (:mod:`faulthandler`, at once, even while the main thread is blocked), to see
    where a node that does not respond is.
    """
    if is_node_process() and _in_main_thread():
        for sig in _SIGNALS:
            signal.signal(sig, _exit_at_once)
        faulthandler.register(STACKS_SIGNAL, all_threads=True)


def on_signal(request_stop: Callable[[int], None]) -> None:
    """In a node process: SIGINT and SIGTERM call ``request_stop(signum)``, nothing else.

    Outside a node process (a test calling ``main``) the handlers are left alone.
    """
    if is_node_process() and _in_main_thread():

        def handler(signum: int, frame: object) -> None:
            request_stop(signum)

        for sig in _SIGNALS:
            signal.signal(sig, handler)


def exit_now(status: int = 0) -> None:
    """In a node process: flush the output and end the process with ``status`` at once.

    Outside a node process it returns (the caller goes on as usual).
    """
    if is_node_process():
        _flush()
        os._exit(status)
