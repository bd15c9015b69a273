"""How a node process runs: the executor, spinning until a stop, rclpy's start-up, ``run_node``."""

from __future__ import annotations

import contextlib
import io
import os
import sys
import threading
from collections.abc import Callable, Iterable, Iterator

import rclpy
from rclpy.context import Context
from rclpy.exceptions import NameValidationException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from hydro_press_control.nodes import shutdown
from hydro_press_control.nodes.ros_parameters import (
    NodeStartupError,
    check_yaml_syntax,
    parameter_files_in,
)
from hydro_press_control.nodes.usage import exit_if_help
from hydro_press_control.parameters import ParameterError

#: Environment variable choosing the nodes' executor: ``events`` (default) or ``single``.
EXECUTOR_ENV = "HYDRO_PRESS_EXECUTOR"


def make_executor(context: Context | None = None) -> Executor:
    """The executor of the nodes: rclpy's EventsExecutor, or ``HYDRO_PRESS_EXECUTOR=single``.

    The EventsExecutor runs the lockstep loop 3 times faster than the SingleThreadedExecutor
    as three processes and more than 10 times faster in one (see docs/nodes.md); timers,
    parameter services and ``use_sim_time`` work with it in Jazzy.  It is still marked
    experimental, hence the way back.
    """
    choice = os.environ.get(EXECUTOR_ENV, "events")
    if choice == "single":
        return SingleThreadedExecutor(context=context)
    if choice != "events":
        raise ValueError(f"{EXECUTOR_ENV}={choice!r}: choose 'events' or 'single'")
    try:
        sys.stderr.fileno()
    except (AttributeError, ValueError, io.UnsupportedOperation):
        # EventsExecutor enables faulthandler on sys.stderr, which then needs a file descriptor
        # (not so under pytest's capsys or in a notebook): give it the process's stderr
        with contextlib.redirect_stderr(sys.__stderr__):
            return EventsExecutor(context=context)
    return EventsExecutor(context=context)


class StopRequest:
    """A stop asked for from a signal handler, carried out by the executor between callbacks.

    :meth:`request` completes :attr:`future`, on which :func:`spin` waits.  A Python signal
    handler runs in the main thread between two bytecodes, possibly while that thread holds a
    lock of rclpy's (``Future.add_done_callback``, which every executor slice calls, holds the
    future's lock; ``create_task`` the executor's): completing the future right there would wait
    for that lock forever.  So :meth:`request` only notes the signal and hands the completion
    to a short-lived thread, which takes the locks once the handler has returned; the executor
    wakes and stops between callbacks, and the context stays valid until the node has been
    destroyed (see ``nodes.shutdown``).  (Jazzy's EventsExecutor supports no guard conditions.)

    Parameters
    ----------
    future : Future, optional
        The future to complete (default: a new one).
    """

    def __init__(self, future: Future | None = None) -> None:
        self.future = future if future is not None else Future()
        self.signal: int | None = None
        self._forwarded: list[Future] = []

    def request(self, signum: int = 0) -> None:
        """Ask for the stop; callable from a signal handler.

        The futures complete soon after, in a thread of their own (see the class).
        """
        self.signal = signum
        threading.Thread(target=self._complete, args=(signum,), daemon=True).start()

    def _complete(self, signum: int) -> None:
        for future in (self.future, *self._forwarded):
            if not future.done():
                future.set_result(signum)

    def forward(self, future: Future) -> None:
        """Complete ``future`` too on a stop (at once if one was asked for already)."""
        self._forwarded.append(future)
        if self.signal is not None and not future.done():
            future.set_result(self.signal)


def spin(
    nodes: Node | Iterable[Node],
    executor: Executor | None = None,
    until: Future | None = None,
) -> None:
    """Spin ``nodes`` until ``until`` is done or their context shuts down.

    Raises ``KeyboardInterrupt`` or ``ExternalShutdownException`` as ``rclpy.spin`` does.
    ``EventsExecutor.spin()`` of Jazzy never returns once a signal shut the context down (it
    busy-loops), so the executor is spun in slices of 0.25 s while the context is ok.
    """
    nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
    context = nodes[0].context
    executor = executor or make_executor(context)
    for node in nodes:
        executor.add_node(node)
    done = until if until is not None else Future()
    try:
        while context.ok() and not done.done():
            executor.spin_until_future_complete(done, timeout_sec=0.25)
    finally:
        for node in nodes:
            executor.remove_node(node)


@contextlib.contextmanager
def shutdown_is_a_stop() -> Iterator[None]:
    """Let Ctrl-C, SIGTERM or a context shut down elsewhere end :func:`spin` quietly.

    ``KeyboardInterrupt`` and ``ExternalShutdownException`` are absorbed, and so is any error
    raised once the context is no longer valid: a signal that lands while the executor builds
    its wait set makes rclpy raise ``RCLError`` ("context is not valid") instead of
    ``ExternalShutdownException``.  Anything raised while the context is still valid is a real
    error and goes on.
    """
    try:
        yield
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise


def spin_until_signal(node: Node) -> None:
    """Spin ``node`` until Ctrl-C, SIGTERM or a shutdown elsewhere, quietly (caller cleans up)."""
    stop = StopRequest()
    shutdown.on_signal(stop.request)
    with shutdown_is_a_stop():
        spin(node, until=stop.future)


def init_rclpy(name: str, args: list[str] | None) -> None:
    """``rclpy.init(args=args)``; a command line rcl refuses exits with status 2 and says why.

    rcl refuses unknown ``--ros-args`` flags (``UnknownROSArgsError``) and malformed rules
    (``-r`` without ``:=``, ``-p`` without a value, an unreadable ``--params-file``) with
    ``RCLError``.
    """
    try:
        # Signals are handled by the process (nodes.shutdown), not by rclpy: see there.
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as err:  # UnknownROSArgsError and RCLError are RuntimeErrors
        text = str(err).strip() or type(err).__name__
        if type(err).__name__ == "UnknownROSArgsError":
            text = f"unknown ROS argument(s) {text} (see `ros2 run --help`, '--ros-args')"
        print(f"{name}: error: invalid command line: {text}", file=sys.stderr)
        sys.exit(2)


#: The DDS discovery range the nodes use unless the environment sets one (README, "Networks").
DISCOVERY_RANGE_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"
DEFAULT_DISCOVERY_RANGE = "LOCALHOST"


def default_discovery_range() -> str:
    """Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the user set it; return the range.

    ROS 2's own default (SUBNET) makes a press reachable from every machine of the subnet on
    its domain; the nodes stay on this machine unless told otherwise (``SUBNET`` or
    ``SYSTEM_DEFAULT``, with ``ROS_STATIC_PEERS`` for chosen peers).
    """
    return os.environ.setdefault(DISCOVERY_RANGE_ENV, DEFAULT_DISCOVERY_RANGE)


def run_node(node_class: Callable[..., Node], name: str, args: list[str] | None = None) -> None:
    """The ``main`` of a node executable, in the demo_nodes_py pattern.

    Checks the ``--params-file`` files, sets the discovery range (:func:`default_discovery_range`),
    initialises rclpy, builds the node and spins it until Ctrl-C or SIGTERM, then destroys it,
    shuts down and exits with status 0 (at once: see :mod:`hydro_press_control.nodes.shutdown`).
    A bad parameter or parameter file prints the message, naming the key, and exits with status 2.
    ``-h`` / ``--help`` prints the usage and the parameters and exits 0 before anything starts.
    """
    exit_if_help(name, sys.modules[node_class.__module__].__doc__, args)
    default_discovery_range()
    files = parameter_files_in(args)
    shutdown.stop_quietly_while_starting()
    try:
        check_yaml_syntax(files)
    except (NodeStartupError, ParameterError) as err:
        print(f"{name}: {err}", file=sys.stderr)
        sys.exit(2)
    init_rclpy(name, args)
    try:
        node = node_class(parameter_files=files)
    except (NodeStartupError, ParameterError, NameValidationException) as err:
        print(f"{name}: {err}", file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(2)
    except Exception:
        # The context shut down under the constructor's feet (rclpy.shutdown from elsewhere;
        # a signal ends a starting node at once): a stop, not an error.
        if rclpy.ok():
            raise
        shutdown.exit_now(0)
        return
    try:
        spin_until_signal(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    shutdown.exit_now(0)
