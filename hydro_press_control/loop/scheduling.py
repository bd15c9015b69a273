"""Real-time scheduling of a node's process: priority, CPU affinity, memory locking.

What ros2_control's ``realtime_tools`` offer a control loop (``thread_priority``,
``cpu_affinity``, ``lock_memory``), for a Python process on Linux:

- priority: ``SCHED_FIFO`` at a priority 1-99 (``os.sched_setscheduler``) for every thread of
  the process, the DDS middleware's receive threads included (threads started later inherit
  it from the thread that starts them);
- CPU affinity: the CPUs the process may run on (``os.sched_setaffinity``), in the Linux CPU
  list format of ``taskset -c`` (``"1"``, ``"0,2-3"``);
- memory locking: ``mlockall(MCL_CURRENT | MCL_FUTURE)`` through ctypes, so that no page of
  the process is paged out (a page fault in the loop costs milliseconds).

Each setting is optional; where the system refuses one (no ``CAP_SYS_NICE``, a container's
limits, RT throttling, another operating system) the process keeps normal scheduling and
:func:`apply_scheduling` says so in its result, for the node to warn.  No ROS.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from dataclasses import dataclass, field

from hydro_press_control.node_parameters import RealtimeNodeParameters, parse_cpu_list

#: ``mlockall`` flags (``<sys/mman.h>`` on Linux): the pages mapped now and those mapped later.
MCL_CURRENT, MCL_FUTURE = 1, 2
#: The range of SCHED_FIFO priorities on Linux (0: normal scheduling, SCHED_OTHER).
PRIORITY_MAX = 99


@dataclass(frozen=True)
class SchedulingRequest:
    """What a node asks for (each part off by default).

    Attributes
    ----------
    priority : int
        SCHED_FIFO priority 1-99; 0: normal scheduling.
    cpus : frozenset of int
        The CPUs to run on; empty: all (no change).
    lock_memory : bool
        ``mlockall`` the process's memory.
    """

    priority: int = 0
    cpus: frozenset[int] = frozenset()
    lock_memory: bool = False

    def __post_init__(self) -> None:
        if not 0 <= self.priority <= PRIORITY_MAX:
            raise ValueError(
                f"thread_priority {self.priority}: a SCHED_FIFO priority is 1-{PRIORITY_MAX} "
                "(0: normal scheduling)"
            )

    @classmethod
    def of(cls, params: RealtimeNodeParameters) -> SchedulingRequest:
        """The request of a node's ``thread_priority``, ``cpu_affinity``, ``lock_memory``."""
        return cls(params.thread_priority, parse_cpu_list(params.cpu_affinity), params.lock_memory)

    @property
    def empty(self) -> bool:
        """Nothing asked for."""
        return not (self.priority or self.cpus or self.lock_memory)


@dataclass
class SchedulingResult:
    """What :func:`apply_scheduling` achieved.

    Attributes
    ----------
    applied : list of str
        One line per setting that took effect (``SCHED_FIFO priority 80 on 12 threads``).
    refused : list of str
        One line per setting the system refused, with its reason (the process keeps its
        previous scheduling for it).
    """

    applied: list[str] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)


def process_threads() -> list[int]:
    """Thread ids of this process (``/proc/self/task``; where there is none: this thread)."""
    try:
        return sorted(int(tid) for tid in os.listdir("/proc/self/task"))
    except OSError:
        return [0]


def _set_priority(priority: int, result: SchedulingResult) -> None:
    if not hasattr(os, "sched_setscheduler"):
        result.refused.append(f"SCHED_FIFO priority {priority}: not offered by this system")
        return
    param = os.sched_param(priority)
    done, errors = 0, []
    for tid in process_threads():
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            done += 1
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        except OSError as err:
            errors.append(err)
    if errors:
        # a part of the process at real-time priority and the rest not is worse than none
        for tid in process_threads():
            try:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass
        first = errors[0]
        result.refused.append(
            f"SCHED_FIFO priority {priority} refused ({first.strerror or first}; it needs root or "
            "CAP_SYS_NICE, or an rtprio limit in /etc/security/limits.conf): normal priority"
        )
        return
    result.applied.append(f"SCHED_FIFO priority {priority} on {done} thread(s)")


def _set_affinity(cpus: frozenset[int], result: SchedulingResult) -> None:
    text = ",".join(map(str, sorted(cpus)))
    if not hasattr(os, "sched_setaffinity"):
        result.refused.append(f"cpu_affinity {text}: not offered by this system")
        return
    available = os.sched_getaffinity(0)
    usable = cpus & available
    if not usable:
        result.refused.append(
            f"cpu_affinity {text}: none of these CPUs is available to this process "
            f"({','.join(map(str, sorted(available)))}): all CPUs"
        )
        return
    errors = []
    for tid in process_threads():
        try:
            os.sched_setaffinity(tid, usable)
        except ProcessLookupError:
            continue
        except OSError as err:
            errors.append(err)
    if errors:
        result.refused.append(f"cpu_affinity {text} refused ({errors[0]}): all CPUs")
        return
    note = "" if usable == cpus else f" (of {text}: the others are not available)"
    result.applied.append(f"cpu_affinity {','.join(map(str, sorted(usable)))}{note}")


def _lock_memory(result: SchedulingResult) -> None:
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name, use_errno=True)
        mlockall = libc.mlockall
    except (OSError, AttributeError, TypeError):
        result.refused.append("lock_memory: mlockall is not offered by this system")
        return
    if mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        errno = ctypes.get_errno()
        result.refused.append(
            f"lock_memory refused ({os.strerror(errno)}; it needs root or CAP_IPC_LOCK, or a "
            "memlock limit above the process's size): memory may be paged"
        )
        return
    result.applied.append("memory locked (mlockall current and future)")


def apply_scheduling(request: SchedulingRequest) -> SchedulingResult:
    """Apply ``request`` to this process; what took effect and what the system refused.

    Memory is locked first (before a real-time priority, the page faults of locking do not
    run at that priority), then the affinity, then the priority.  Never raises for a refusal.
    """
    result = SchedulingResult()
    if request.lock_memory:
        _lock_memory(result)
    if request.cpus:
        _set_affinity(request.cpus, result)
    if request.priority:
        _set_priority(request.priority, result)
    return result
