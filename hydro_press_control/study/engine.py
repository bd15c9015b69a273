"""Running a study on Dask: a local cluster or an existing one, batches, parts, resume, Ctrl-C.

This is the one module of the package that imports ``dask.distributed`` (the ``study`` extra:
``pip install hydro_press_control[study]``).

* The cluster: a ``LocalCluster`` with one single-threaded worker process per core (or
  ``workers``), or the scheduler at ``scheduler`` (``tcp://HOST:PORT``), whose workers must have
  this package installed.
* Each worker compiles (or loads from numba's on-disk cache) the numerical kernels once, when it
  starts (:class:`WarmUpPlugin`), not per run.
* The runs go out in batches (one Dask task per batch, a few per worker, so that a batch's
  scheduling cost is small against its runs); each finished batch is written at once as a
  Parquet part, so an interrupted study keeps every finished batch and ``resume`` runs only the
  missing samples.  A batch that fails as a whole (a worker lost) is recorded as failed runs.
* Ctrl-C cancels the pending batches, closes the cluster and raises :class:`StudyInterrupted`.

:class:`Evaluator` keeps one cluster for many small sets of runs whose rows come back in memory
(``hydro-press-tune`` evaluates each candidate design over the same presses): a run's row
depends on its task alone, never on the worker or the batch that ran it.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydro_press_control.study import table
from hydro_press_control.study.run import run_batch, task_row, warm_up
from hydro_press_control.study.sampling import RunTask, plan_runs
from hydro_press_control.study.spec import StudySpec

try:
    import dask
    import distributed
    from distributed import Client, LocalCluster, as_completed
    from distributed.diagnostics.plugin import WorkerPlugin
except ImportError as err:  # pragma: no cover - depends on the environment
    raise ImportError(
        "hydro-press-study needs Dask and pyarrow: pip install hydro_press_control[study]"
    ) from err

#: The file that ties an output directory to its study (for ``resume``).
STUDY_FILE = "study.json"

#: Most runs per batch.
MAX_BATCH = 25

#: Batches per worker aimed at (load balance at the end of the study against scheduling cost).
BATCHES_PER_WORKER = 4

#: Batches in flight per worker (the rest wait on this side until one finishes).
IN_FLIGHT_PER_WORKER = 2 * BATCHES_PER_WORKER

#: Dask settings of a local cluster: its event loops tick and its monitors sample less often
#: than Dask's defaults (made for interactive dashboards), and the workers run no statistical
#: profiler, which halves the scheduler process's CPU time per run (benchmarks/bench_study.py).
LOCAL_DASK_CONFIG = {
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.profile.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
}

#: How long to wait for the workers of an existing cluster [s].
WORKER_TIMEOUT_S = 60.0


class StudyError(RuntimeError):
    """The study cannot run as asked (output directory, cluster); the message says why."""


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C: the finished batches are kept; ``done`` of ``total`` runs are on disk."""

    def __init__(self, done: int, total: int, out_dir: Path) -> None:
        super().__init__(f"interrupted: {done} of {total} runs kept in {out_dir}")
        self.done, self.total, self.out_dir = done, total, out_dir


class WarmUpPlugin(WorkerPlugin):
    """Compile the kernels when a worker starts (once per worker process)."""

    name = "hydro-press-warm-up"

    def setup(self, worker: Any) -> None:  # noqa: D102
        warm_up()


@dataclass
class EngineStats:
    """How the study ran.

    Attributes
    ----------
    workers : int
        Workers of the cluster.
    batch_size : int
        Runs per batch.
    runs_done : int
        Runs computed by this invocation (resumed ones excluded).
    runs_resumed : int
        Runs found finished in the output directory.
    startup_s : float
        Wall time to start (or reach) the cluster and warm its workers up.
    compute_s : float
        Wall time from the first batch sent to the last result written.
    worker_cpu_s, client_cpu_s : float
        CPU time of the workers' processes and of this process over the compute phase (the
        cost of the runs and of the engine, whatever else the machine runs meanwhile).
    """

    workers: int = 0
    batch_size: int = 0
    runs_done: int = 0
    runs_resumed: int = 0
    startup_s: float = 0.0
    compute_s: float = 0.0
    worker_cpu_s: float = 0.0
    client_cpu_s: float = 0.0

    @property
    def runs_per_s(self) -> float | None:
        """Throughput of the compute phase."""
        return self.runs_done / self.compute_s if self.compute_s > 0 else None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "workers": self.workers,
            "batch_size": self.batch_size,
            "runs_done": self.runs_done,
            "runs_resumed": self.runs_resumed,
            "startup_s": self.startup_s,
            "compute_s": self.compute_s,
            "runs_per_s": self.runs_per_s,
            "worker_cpu_s": self.worker_cpu_s,
            "client_cpu_s": self.client_cpu_s,
            "dask_version": distributed.__version__,
        }


def _prepare_out_dir(spec: StudySpec, out_dir: Path, resume: bool) -> None:
    marker = out_dir / STUDY_FILE
    fingerprint = spec.fingerprint()
    if marker.exists() or table.part_files(out_dir):
        if not resume:
            raise StudyError(
                f"{out_dir} holds results of a study already; use --resume to "
                "continue it, or choose another --out"
            )
        if marker.exists():
            try:
                previous = json.loads(marker.read_text(encoding="utf-8"))
            except (OSError, ValueError) as err:
                raise StudyError(f"{marker}: unreadable ({err})") from err
            if previous.get("fingerprint") != fingerprint:
                raise StudyError(
                    f"{out_dir} holds a different study (from "
                    f"{previous.get('source')}): --resume needs the same study "
                    "file (samples, seed, profiles, governors, params, "
                    "uncertainty)"
                )
    out_dir.mkdir(parents=True, exist_ok=True)
    marker.write_text(
        json.dumps(
            {
                "fingerprint": fingerprint,
                "source": spec.source,
                "total_runs": spec.total_runs,
                "parameter_keys": list(spec.parameter_keys),
            },
            indent=2,
        )
        + "\n",
        encoding="utf-8",
    )


def batches(tasks: Sequence[RunTask], size: int) -> list[list[RunTask]]:
    """``tasks`` cut into consecutive batches of at most ``size``."""
    return [list(tasks[i : i + size]) for i in range(0, len(tasks), size)]


def choose_batch_size(runs: int, workers: int) -> int:
    """About :data:`BATCHES_PER_WORKER` batches per worker, at most :data:`MAX_BATCH` runs each."""
    return max(1, min(MAX_BATCH, math.ceil(runs / max(1, workers * BATCHES_PER_WORKER))))


def _failed_rows(
    spec: StudySpec, batch: Sequence[RunTask], err: BaseException
) -> list[dict[str, Any]]:
    error = f"batch lost: {type(err).__name__}: {err}"
    return [task_row(spec, task, "failed", error) for task in batch]


def _process_cpu_s() -> float:
    """CPU time of the calling process [s] (run on every worker by ``Client.run``)."""
    return time.process_time()


class _Progress:
    """tqdm on the terminal (runs done, runs per second, time left), or nothing."""

    def __init__(self, total: int, initial: int, enabled: bool) -> None:
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total,
                initial=initial,
                unit="run",
                file=sys.stderr,
                desc="hydro-press-study",
                mininterval=0.5,
            )

    def update(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _connect(workers: int | None, scheduler: str | None) -> tuple[Client, LocalCluster | None]:
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as err:
            raise StudyError(f"--scheduler {scheduler}: cannot connect ({err})") from err
        try:
            client.wait_for_workers(1, timeout=WORKER_TIMEOUT_S)
        except TimeoutError as err:
            client.close()
            raise StudyError(
                f"--scheduler {scheduler}: no worker joined within {WORKER_TIMEOUT_S:g} s"
            ) from err
        return client, None
    n = workers or os.cpu_count() or 1
    # The worker processes start with SIGINT ignored (a disposition that survives exec), so
    # that Ctrl-C, which a terminal sends to the whole process group, reaches only this
    # process: it cancels the work and closes the cluster in order.
    previous = (
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if threading.current_thread() is threading.main_thread()
        else None
    )
    try:
        # on this machine only; the scheduler's HTTP endpoint (and the dashboard, where bokeh
        # is installed) on a free port; the workers' own logs silenced (a worker still running
        # a batch when Ctrl-C closes the cluster logs lost heartbeats; a lost batch is recorded
        # in the table all the same)
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",
            silence_logs=logging.CRITICAL,
            env={"OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"},
        )
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    return Client(cluster), cluster


def compute(
    spec: StudySpec,
    out_dir: str | os.PathLike[str],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = False,
    batch_size: int | None = None,
    on_part: Callable[[Path, int], None] | None = None,
) -> EngineStats:
    """Run every unfinished sample of ``spec`` and write the parts into ``out_dir/parts``.

    Parameters
    ----------
    spec : StudySpec
        The study.
    out_dir : path
        Output directory (created).
    workers : int, optional
        Worker processes of the local cluster (default: one per core).  Ignored with
        ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler, ``tcp://HOST:PORT``.
    resume : bool
        Continue the study already in ``out_dir`` (same study file), skipping finished runs.
    progress : bool
        Show a progress bar on stderr.
    batch_size : int, optional
        Runs per Dask task (default: :func:`choose_batch_size`).
    on_part : callable, optional
        Called as ``on_part(path, runs_written_so_far)`` after each part is written.

    Raises
    ------
    StudyError
        Output directory or cluster problems.
    StudyInterrupted
        On Ctrl-C, after the pending work is cancelled and the cluster closed.
    """
    out = Path(out_dir)
    _prepare_out_dir(spec, out, resume)
    tasks = plan_runs(spec)
    finished = table.finished_runs(out)
    todo = [t for t in tasks if t.run not in finished]
    stats = EngineStats(runs_resumed=len(tasks) - len(todo))
    if not todo:
        return stats
    with dask.config.set(LOCAL_DASK_CONFIG if scheduler is None else {}):
        return _compute(
            spec, out, tasks, todo, stats, workers, scheduler, progress, batch_size, on_part
        )


def _compute(
    spec: StudySpec,
    out: Path,
    tasks: Sequence[RunTask],
    todo: Sequence[RunTask],
    stats: EngineStats,
    workers: int | None,
    scheduler: str | None,
    progress: bool,
    batch_size: int | None,
    on_part: Callable[[Path, int], None] | None,
) -> EngineStats:
    started = time.perf_counter()
    try:
        client, cluster = _connect(workers, scheduler)
    except KeyboardInterrupt as err:
        raise StudyInterrupted(stats.runs_resumed, len(tasks), out) from err
    bar: _Progress | None = None
    pending: list[Any] = []
    try:
        client.register_plugin(WarmUpPlugin())
        stats.workers = len(client.scheduler_info(n_workers=-1)["workers"])
        stats.batch_size = batch_size or choose_batch_size(len(todo), stats.workers)
        spec_future = client.scatter(spec, broadcast=True, hash=False)
        work = iter(batches(todo, stats.batch_size))
        stats.startup_s = time.perf_counter() - started
        bar = _Progress(len(tasks), stats.runs_resumed, progress)
        cpu0 = client.run(_process_cpu_s)
        client_cpu0 = time.process_time()
        t0 = time.perf_counter()
        batch_of: dict[object, list[RunTask]] = {}  # by the futures' keys

        def submit() -> Any:
            batch = next(work, None)
            if batch is None:
                return None
            future = client.submit(run_batch, spec_future, batch, pure=False)
            batch_of[future.key] = batch
            pending.append(future)
            return future

        # a bounded window of batches in flight: the scheduler holds little, Ctrl-C stops soon
        window = [
            f
            for f in (submit() for _ in range(IN_FLIGHT_PER_WORKER * stats.workers))
            if f is not None
        ]
        running = as_completed(window)
        for future in running:
            try:
                rows = future.result()
            except Exception as err:
                rows = _failed_rows(spec, batch_of[future.key], err)
            path = table.write_part(out, rows)
            stats.runs_done += len(rows)
            bar.update(len(rows))
            if on_part is not None:
                on_part(path, stats.runs_done)
            pending.remove(future)
            del batch_of[future.key]
            future.release()
            following = submit()
            if following is not None:
                running.add(following)
        stats.compute_s = time.perf_counter() - t0
        stats.client_cpu_s = time.process_time() - client_cpu0
        cpu1 = client.run(_process_cpu_s)
        stats.worker_cpu_s = sum(cpu1[w] - cpu0[w] for w in cpu1 if w in cpu0)
    except KeyboardInterrupt as err:
        if pending:
            client.cancel(pending)
        raise StudyInterrupted(stats.runs_resumed + stats.runs_done, len(tasks), out) from err
    finally:
        if bar is not None:
            bar.close()
        client.close()
        if cluster is not None:
            cluster.close()
    return stats


class Evaluator:
    """One cluster for many evaluations: runs tasks of ``spec`` and returns their rows in order.

    Use as a context manager (the cluster closes on exit)::

        with Evaluator(spec, workers=2) as evaluator:
            rows = evaluator.run(tasks)

    Parameters
    ----------
    spec : StudySpec
        The study the tasks belong to (sent to every worker once).
    workers : int, optional
        Worker processes of the local cluster (default: one per core).
    scheduler : str, optional
        Address of an existing Dask scheduler, ``tcp://HOST:PORT``.

    Raises
    ------
    StudyError
        The cluster cannot be reached.
    """

    def __init__(
        self, spec: StudySpec, *, workers: int | None = None, scheduler: str | None = None
    ) -> None:
        started = time.perf_counter()
        self.client: Client | None = None
        self.cluster: LocalCluster | None = None
        self._config: Any = dask.config.set(LOCAL_DASK_CONFIG if scheduler is None else {})
        self._config.__enter__()
        try:
            client, self.cluster = _connect(workers, scheduler)
            self.client = client
            client.register_plugin(WarmUpPlugin())
            self.workers = len(client.scheduler_info(n_workers=-1)["workers"])
            self._spec = client.scatter(spec, broadcast=True, hash=False)
            self._cpu0 = client.run(_process_cpu_s)
        except BaseException:
            self.close()
            raise
        self.spec = spec
        self.startup_s = time.perf_counter() - started
        self.runs_done = 0
        self.compute_s = 0.0

    def _client(self) -> Client:
        if self.client is None:
            raise StudyError("the evaluator's cluster is closed")
        return self.client

    def worker_cpu_s(self) -> float:
        """CPU time the workers' processes spent since the cluster was reached [s]."""
        now = self._client().run(_process_cpu_s)
        return float(sum(now[w] - self._cpu0[w] for w in now if w in self._cpu0))

    def run(self, tasks: Sequence[RunTask], batch_size: int | None = None) -> list[dict[str, Any]]:
        """The rows of ``tasks`` (:func:`~hydro_press_control.study.run.run_task`), in order.

        A batch lost as a whole (a worker died) gives failed rows.  Ctrl-C cancels the batches
        and propagates.
        """
        if not tasks:
            return []
        t0 = time.perf_counter()
        client = self._client()
        size = batch_size or choose_batch_size(len(tasks), self.workers)
        parts = batches(tasks, size)
        futures = [client.submit(run_batch, self._spec, batch, pure=False) for batch in parts]
        rows: list[dict[str, Any]] = []
        try:
            for batch, future in zip(parts, futures, strict=True):
                try:
                    rows.extend(future.result())
                except Exception as err:
                    rows.extend(_failed_rows(self.spec, batch, err))
        except KeyboardInterrupt:
            client.cancel(futures)
            raise
        finally:
            for future in futures:
                future.release()
        self.runs_done += len(rows)
        self.compute_s += time.perf_counter() - t0
        return rows

    def close(self) -> None:
        """Close the client and the local cluster (once)."""
        client = getattr(self, "client", None)
        cluster = getattr(self, "cluster", None)
        self.client = self.cluster = None
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        if self._config is not None:
            self._config.__exit__(None, None, None)
            self._config = None

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
