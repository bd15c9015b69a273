"""Real-time scheduling of a node's process: the parameters, and what the system grants.

Priorities are changed in child processes only (the test process keeps normal scheduling).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from hydro_press_control.loop.scheduling import SchedulingRequest, apply_scheduling
from hydro_press_control.node_parameters import (
    ControllerNodeParameters,
    GovernorNodeParameters,
    ParameterError,
    PlantNodeParameters,
    parse_cpu_list,
)

LINUX = sys.platform.startswith("linux")


@pytest.mark.parametrize(
    "text, cpus",
    [("", set()), (" ", set()), ("1", {1}), ("0,2-3", {0, 2, 3}), (" 3 , 1-2 ", {1, 2, 3})],
)
def test_cpu_lists_read_as_taskset_takes_them(text: str, cpus: set[int]) -> None:
    assert parse_cpu_list(text) == cpus


@pytest.mark.parametrize(
    "text, what", [("a", "'a'"), ("1,", "''"), ("3-1", "'3-1'"), ("-1", "'-1'")]
)
def test_a_malformed_cpu_list_is_refused_naming_the_entry(text: str, what: str) -> None:
    with pytest.raises(ValueError, match=what):
        parse_cpu_list(text)


@pytest.mark.parametrize(
    "cls", [PlantNodeParameters, ControllerNodeParameters, GovernorNodeParameters]
)
def test_the_loop_nodes_have_the_scheduling_parameters_off_by_default(cls) -> None:
    params = cls.default()
    assert (params.thread_priority, params.cpu_affinity, params.lock_memory) == (0, "", False)
    assert SchedulingRequest.of(params).empty
    with pytest.raises(ParameterError, match=r"cpu_affinity: .*'x'"):
        params.replace(cpu_affinity="0,x")
    with pytest.raises(ParameterError, match="thread_priority"):
        params.replace(thread_priority=100)


def test_nothing_asked_nothing_changed() -> None:
    result = apply_scheduling(SchedulingRequest())
    assert result.applied == [] and result.refused == []


def run_child(code: str) -> dict:
    """Run ``code`` in a child Python (which prints one JSON line) and return what it printed."""
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not LINUX, reason="SCHED_FIFO and sched_setaffinity are Linux calls")
def test_a_priority_is_given_to_every_thread_or_refused_with_normal_priority() -> None:
    child = run_child(
        """
        import json, os, threading
        from hydro_press_control.loop.scheduling import SchedulingRequest, apply_scheduling
        stop = threading.Event()
        worker = threading.Thread(target=stop.wait)  # a thread started before: a DDS thread
        worker.start()
        cpu = min(os.sched_getaffinity(0))
        result = apply_scheduling(SchedulingRequest(priority=1, cpus=frozenset({cpu})))
        tids = [int(t) for t in os.listdir("/proc/self/task")]
        policies = sorted({os.sched_getscheduler(t) for t in tids})
        affinities = sorted({tuple(sorted(os.sched_getaffinity(t))) for t in tids})
        stop.set()
        print(json.dumps({"applied": result.applied, "refused": result.refused,
                          "policies": policies, "affinities": affinities, "cpu": cpu,
                          "fifo": os.SCHED_FIFO, "other": os.SCHED_OTHER}))
        """
    )
    assert [[child["cpu"]]] == child["affinities"]
    if child["refused"]:  # no privilege here: said, and normal priority for every thread
        assert "normal priority" in child["refused"][0]
        assert child["policies"] == [child["other"]]
    else:
        assert any("SCHED_FIFO priority 1" in line for line in child["applied"])
        assert child["policies"] == [child["fifo"]]


@pytest.mark.skipif(not LINUX, reason="SCHED_FIFO is a Linux call")
def test_a_refused_priority_is_a_warning_and_the_process_keeps_normal_priority() -> None:
    child = run_child(
        """
        import json, os
        from hydro_press_control.loop import scheduling
        def refuse(tid, policy, param):
            raise PermissionError(1, "Operation not permitted")
        scheduling.os.sched_setscheduler = refuse  # as for a user without CAP_SYS_NICE
        result = scheduling.apply_scheduling(scheduling.SchedulingRequest(priority=80))
        print(json.dumps({"applied": result.applied, "refused": result.refused,
                          "policy": os.sched_getscheduler(0), "other": os.SCHED_OTHER}))
        """
    )
    assert child["applied"] == []
    assert child["refused"] == [
        "SCHED_FIFO priority 80 refused (Operation not permitted; it needs root or "
        "CAP_SYS_NICE, or an rtprio limit in /etc/security/limits.conf): normal priority"
    ]
    assert child["policy"] == child["other"]


@pytest.mark.skipif(not LINUX, reason="sched_setaffinity is a Linux call")
def test_an_affinity_to_cpus_the_process_cannot_use_is_refused() -> None:
    result = apply_scheduling(SchedulingRequest(cpus=frozenset({4096})))
    assert result.applied == []
    assert "none of these CPUs is available" in result.refused[0]
    assert os.sched_getaffinity(0)  # unchanged
