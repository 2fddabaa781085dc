""":class:`helpers.ProcessGroup`, which the tests use for processes that start processes
(the Ray head, the signal tests' driver, ``p2os-sim``...): whatever way its owner leaves, the
whole tree ends and the stop checks that nothing of it is left."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from helpers import ProcessGroup, wait_until

pytestmark = [
    pytest.mark.timeout(120),
    pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc"),
]

#: Prints the pids of: itself, a child, a child in a session of its own; ignores SIGTERM.
TREE = textwrap.dedent(
    """
    import os, signal, subprocess, sys, time
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)"])
    escaped = subprocess.Popen(
        [sys.executable, "-c", "import time; time.sleep(300)"], start_new_session=True
    )
    print(os.getpid(), child.pid, escaped.pid, flush=True)
    time.sleep(300)
    """
)


def alive(pid: int) -> bool:
    """``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def group_gone(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    return False


def start_tree(**kwargs: object) -> tuple[ProcessGroup, list[int]]:
    group = ProcessGroup([sys.executable, "-c", TREE], stdout=subprocess.PIPE, text=True, **kwargs)
    pids = [int(p) for p in group.proc.stdout.readline().split()]
    assert len(pids) == 3 and all(alive(p) for p in pids)
    assert set(pids) <= set(group.members())  # the escaped one by its tag
    return group, pids


@pytest.mark.parametrize("interrupt", [RuntimeError, KeyboardInterrupt])
def test_an_owner_interrupted_inside_the_block_leaves_nothing(interrupt: type) -> None:
    with pytest.raises(interrupt):
        group, pids = start_tree(term_wait_s=0.5)
        with group:
            raise interrupt()
    assert group_gone(group.pgid)  # stop() polled for it, and it raised ProcessLookupError
    assert not group.members() and not [p for p in pids if alive(p)]
    assert group.proc.returncode == -signal.SIGKILL  # it ignored SIGTERM


def test_a_tree_that_ends_on_sigterm_is_not_killed() -> None:
    with ProcessGroup([sys.executable, "-c", "import time; time.sleep(300)"]) as group:
        assert wait_until(lambda: bool(group.members()))
    assert group.proc.returncode == -signal.SIGTERM
    assert group_gone(group.pgid)


def test_stop_fails_when_something_survives(monkeypatch: pytest.MonkeyPatch) -> None:
    group, pids = start_tree(term_wait_s=0.2, gone_wait_s=1.0)
    real = group._signal_all

    def leader_only(sig: int) -> None:  # a stop that forgets the leader's children
        with contextlib.suppress(ProcessLookupError):
            os.kill(pids[0], signal.SIGKILL)

    monkeypatch.setattr(group, "_signal_all", leader_only)
    try:
        with pytest.raises(AssertionError, match=f"processes of group {group.pgid} left"):
            group.stop()
    finally:
        real(signal.SIGKILL)
    assert wait_until(lambda: not group.members(), timeout=30)


def test_an_owner_that_exits_without_stopping_still_leaves_nothing(tmp_path: Path) -> None:
    owner = textwrap.dedent(
        f"""
        import subprocess, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from helpers import ProcessGroup
        group = ProcessGroup([sys.executable, "-c", {TREE!r}], stdout=subprocess.PIPE,
                             text=True, term_wait_s=0.5)
        print(group.proc.stdout.readline().strip(), flush=True)
        sys.exit(0)  # no stop(): the atexit backstop does it
        """
    )
    result = subprocess.run(
        [sys.executable, "-c", owner], capture_output=True, text=True, timeout=90
    )
    assert result.returncode == 0, result.stderr
    pids = [int(p) for p in result.stdout.split()]
    assert len(pids) == 3
    assert wait_until(lambda: not [p for p in pids if alive(p)], timeout=10), pids
    assert group_gone(pids[0])
