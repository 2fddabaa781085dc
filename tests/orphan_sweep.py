"""Helper of ``tests/test_bench_resume.py``: a ``--workers 2`` sweep whose runs never end.

Run as a script, it starts two pool workers (``run_local`` with the ``spawn`` pool), each
inside a run that sleeps for ten minutes, prints ``workers PID PID`` once both report
progress, and waits; the test then kills it with SIGKILL and watches the workers.
With ``FACL_NAV_TEST_NO_PDEATHSIG=1`` the workers do not arm ``prctl(PR_SET_PDEATHSIG)``,
so only the portable watcher thread can end them.

The module level runs in the workers too (``spawn`` imports the main script as
``__mp_main__``): that is how they know the agent ``sleeper``.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from typing import Any

import numpy as np

import facl_nav  # noqa: F401  (registers the env ids)
from facl_nav.bench import agents as bench_agents
from facl_nav.bench import backends
from facl_nav.bench.runner import RunSpec

#: How long a run sleeps (s): far longer than the test waits.
SLEEP_S = 600.0


class Sleeper:
    """Turns on the spot when evaluated."""

    def predict(self, obs: Any, **_: Any) -> tuple[np.ndarray, None]:
        return np.full((len(obs), 1), 0.5, dtype=np.float32), None


def _learn(agent: Sleeper, steps: int) -> None:
    backends._worker_progress(1)  # tell the parent this worker is inside its run
    time.sleep(SLEEP_S)


bench_agents.AGENTS["sleeper"] = bench_agents.AgentEntry(
    "sleeper",
    action_type=lambda env_id: "continuous",
    build=lambda make_env, seed, env_id, threads: Sleeper(),
    learn=_learn,
)
if os.environ.get("FACL_NAV_TEST_NO_PDEATHSIG"):
    backends.set_parent_death_signal = lambda sig=None: False


def main() -> None:
    specs = [
        RunSpec("facl_nav/ObstacleAvoidance-v0", "sleeper", seed, 10, 10, 1) for seed in range(2)
    ]
    started = 0

    def on_progress(n: int) -> None:
        nonlocal started
        started += n
        if started == len(specs):
            pids = sorted(p.pid for p in mp.active_children())
            print("workers", *pids, flush=True)

    backends.run_local(specs, 2, on_result=lambda spec, record: None, on_progress=on_progress)


if __name__ == "__main__":
    main()
