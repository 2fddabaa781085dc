"""Where runs execute: in this process, in a local process pool, or as Ray tasks.

Every backend takes the same list of :class:`~facl_nav.bench.runner.RunSpec` and calls
``on_result(spec, record)`` in the calling process as soon as a run ends (the caller writes
it to disk there), and ``on_progress(n)`` with env steps done. A run executes the same
code, with the same seed and the same torch thread count, on every backend, so the
numbers it produces (all but wall times) do not depend on the backend.

* ``local`` with one worker: runs execute one after the other in this process.
* ``local`` with W > 1 workers: a ``spawn`` process pool (no fork of a process that may
  hold torch's thread pools); progress comes back through a multiprocessing queue.
* ``ray``: one Ray task per run (``num_cpus=1``, no retries). Without an address Ray
  starts a new local instance with ``workers`` CPUs (never a cluster left running on the
  machine); with one it joins that cluster. If Ray is already initialised in this process
  (a test fixture, a notebook) it is used as it is. Progress comes back through a
  ``ray.util.queue.Queue``.

A worker that dies (segfault, out of memory) is reported as a crashed run with the error
the backend gave; the other runs go on. A pool worker whose parent dies (killed with
SIGKILL, say, so that nothing could stop its pool) ends itself at once
(:func:`watch_parent`): on Linux the kernel sends it SIGKILL (``prctl(PR_SET_PDEATHSIG)``);
everywhere a watcher thread waits on multiprocessing's parent sentinel and polls
``os.getppid()``, and exits the process when the parent is gone.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import multiprocessing.connection as mp_connection
import os
import queue as queue_mod
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from facl_nav.bench.runner import RunSpec, execute_run

ResultFn = Callable[[RunSpec, dict], None]
ProgressFn = Callable[[int], None]

BACKENDS = ("local", "ray")

#: How often the parent drains the progress queue (s).
_POLL_S = 0.2


def crash_record(spec: RunSpec, exc: BaseException, where: str) -> dict[str, Any]:
    """A record for a run whose worker failed outside :func:`execute_run`."""
    now = time.time()
    return {
        "run_id": spec.run_id,
        "spec": spec.to_dict(),
        "identity": spec.identity(),
        "status": "error",
        "started_at": now,
        "finished_at": now,
        "duration_s": 0.0,
        "error": {
            "type": type(exc).__name__,
            "message": f"{where}: {exc}",
            "traceback": "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)),
        },
    }


# --- parent death ---------------------------------------------------------------------------
#: How often a pool worker's watcher checks that its parent is alive (s).
PARENT_POLL_S = 0.5
#: Exit status of a pool worker that ended because its parent died.
ORPHAN_EXIT_CODE = 75
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def set_parent_death_signal(sig: int = signal.SIGKILL) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux
    ``prctl(PR_SET_PDEATHSIG)``, through ctypes). Returns False where that is not
    available (other systems, no libc): :func:`watch_parent`'s thread then does the job.

    The signal is tied to the parent *thread* that started this process: the pool is
    started and shut down by the thread that calls :func:`run_local`.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _parent_gone(parent_pid: int, sentinel: Any, timeout: float) -> bool:
    """Wait up to ``timeout`` s; True as soon as the parent has died."""
    if sentinel is not None:
        if mp_connection.wait([sentinel], timeout=timeout):
            return True  # the parent's end of the sentinel closed: it exited
    else:
        time.sleep(timeout)
    return os.getppid() != parent_pid


def _watch(parent_pid: int, sentinel: Any, poll_s: float) -> None:
    while not _parent_gone(parent_pid, sentinel, poll_s):
        pass
    os._exit(ORPHAN_EXIT_CODE)


def watch_parent(parent_pid: int, poll_s: float = PARENT_POLL_S) -> threading.Thread | None:
    """End this process as soon as its parent, ``parent_pid``, dies.

    Arms :func:`set_parent_death_signal` (SIGKILL) where it exists, and starts a daemon
    thread that waits on :func:`multiprocessing.parent_process`'s sentinel (if this process
    was started by multiprocessing) and checks ``os.getppid()`` every ``poll_s`` s; when
    the parent is gone it calls ``os._exit(ORPHAN_EXIT_CODE)``. If the parent is already
    gone the process exits here. Returns the thread.
    """
    set_parent_death_signal(signal.SIGKILL)
    if os.getppid() != parent_pid:  # died before the signal was armed
        os._exit(ORPHAN_EXIT_CODE)
    parent = mp.parent_process()
    sentinel = parent.sentinel if parent is not None else None
    thread = threading.Thread(
        target=_watch, args=(parent_pid, sentinel, poll_s), name="parent-watch", daemon=True
    )
    thread.start()
    return thread


# --- local --------------------------------------------------------------------------------
_worker_queue: Any = None


def _init_worker(progress_queue: Any, parent_pid: int | None = None) -> None:
    """Pool worker start-up: keep the progress queue, and end with the parent."""
    global _worker_queue
    _worker_queue = progress_queue
    if parent_pid is not None:
        watch_parent(parent_pid)


def _worker_progress(n: int) -> None:
    if _worker_queue is not None:
        _worker_queue.put(n)


def _pool_execute(spec_dict: dict[str, Any]) -> dict[str, Any]:
    return execute_run(spec_dict, _worker_progress)


def _drain(q: Any, on_progress: ProgressFn) -> None:
    while True:
        try:
            n = q.get_nowait()
        except queue_mod.Empty:  # ray.util.queue.Empty is a subclass
            return
        on_progress(int(n))


def run_local(
    specs: Sequence[RunSpec],
    workers: int,
    on_result: ResultFn,
    on_progress: ProgressFn,
) -> None:
    """Run specs in this process (``workers == 1``) or in a spawn process pool."""
    if workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers}")
    if workers == 1 or len(specs) <= 1:
        for spec in specs:
            on_result(spec, execute_run(spec, on_progress))
        return
    ctx = mp.get_context("spawn")
    progress_queue = ctx.Queue()
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(specs)),
        mp_context=ctx,
        initializer=_init_worker,
        initargs=(progress_queue, os.getpid()),
    )
    futures: dict[Future, RunSpec] = {}
    try:
        for spec in specs:
            futures[pool.submit(_pool_execute, spec.to_dict())] = spec
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=_POLL_S, return_when=FIRST_COMPLETED)
            _drain(progress_queue, on_progress)
            for fut in done:
                spec = futures[fut]
                try:
                    record = fut.result()
                except Exception as exc:  # the worker process died
                    record = crash_record(spec, exc, "local worker failed")
                on_result(spec, record)
        _drain(progress_queue, on_progress)
    except BaseException:
        # Interrupted (or the parent failed): drop queued runs and stop the running ones;
        # every run that ended is already written by on_result.
        workers_alive = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in workers_alive:
            if proc.is_alive():
                proc.terminate()
        raise
    else:
        pool.shutdown(wait=True)
    finally:
        progress_queue.close()


# --- ray ----------------------------------------------------------------------------------
def _ray_execute(spec_dict: dict[str, Any], progress_queue: Any) -> dict[str, Any]:
    def progress(n: int) -> None:
        progress_queue.put_nowait(n)

    return execute_run(spec_dict, progress)


def init_ray(address: str | None, workers: int) -> bool:
    """Connect to the Ray cluster at ``address``, or start a local instance of ``workers``
    CPUs, unless Ray is already initialised; True when this call started it (the caller
    then shuts it down)."""
    import ray

    if ray.is_initialized():
        return False
    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        # "local": a new instance, never a cluster that `ray start` left on this machine
        ray.init(address="local", num_cpus=workers, include_dashboard=False, log_to_driver=False)
    return True


def run_ray(
    specs: Sequence[RunSpec],
    workers: int,
    on_result: ResultFn,
    on_progress: ProgressFn,
    address: str | None = None,
) -> None:
    """Run specs as Ray tasks (see the module docstring for how Ray is started)."""
    try:
        import ray
        from ray.util.queue import Queue
    except ImportError as exc:
        raise RuntimeError(
            "the ray backend needs Ray: pip install 'facl-nav[ray]' (or 'ray[default]')"
        ) from exc
    if workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers}")
    started_here = init_ray(address, workers)
    try:
        progress_queue = Queue()
        remote = ray.remote(num_cpus=1, max_retries=0)(_ray_execute)
        refs = {remote.remote(spec.to_dict(), progress_queue): spec for spec in specs}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1, timeout=_POLL_S)
                _drain(progress_queue, on_progress)
                for ref in done:
                    spec = refs[ref]
                    try:
                        record = ray.get(ref)
                    except Exception as exc:  # the task's worker died
                        record = crash_record(spec, exc, "ray task failed")
                    on_result(spec, record)
            _drain(progress_queue, on_progress)
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
        finally:
            progress_queue.shutdown()
    finally:
        if started_here:
            ray.shutdown()
