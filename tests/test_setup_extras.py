"""Set-up where users are (issue 9, deliverable 3): one extra installs everything, the core
needs none, and a command whose extra is missing says which one to install, without a
traceback. The missing modules are made unimportable in a subprocess
(``sys.modules[name] = None``), as on a machine without them."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from facl_nav import cli

ROOT = Path(__file__).parents[1]


def _extras() -> dict[str, list[str]]:
    """pyproject.toml's optional dependencies (tomllib is Python >= 3.11; else tomli)."""
    try:
        import tomllib
    except ImportError:  # Python 3.10
        tomllib = pytest.importorskip("tomli")
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]


def _run_without(modules: list[str], argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """``facl-nav ARGV`` in a new interpreter in which ``modules`` cannot be imported."""
    driver = (
        "import sys\n"
        f"for name in {modules!r}:\n"
        "    sys.modules[name] = None\n"
        "from facl_nav.cli import main\n"
        f"sys.exit(main({argv!r}))\n"
    )
    env = {"SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"}
    return subprocess.run(
        [sys.executable, "-c", driver],
        cwd=cwd,
        env={**env, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=240,
    )


def _assert_names_extra(result: subprocess.CompletedProcess, extra: str) -> None:
    output = result.stdout + result.stderr
    assert result.returncode == cli.EXIT_MISSING_EXTRA, output
    assert "Traceback" not in output, output
    assert f"pip install 'facl-nav[{extra}]'" in result.stderr, output
    assert len(result.stderr.strip().splitlines()) == 1, output  # one line, no dump


def test_train_with_an_sb3_agent_without_sb3(tmp_path: Path) -> None:
    result = _run_without(
        ["stable_baselines3"],
        ["train", "--env", "facl_nav/GoalSeeking-v1", "--agent", "ppo", "--steps", "64",
         "--out", str(tmp_path / "ppo"), "--no-progress"],
        tmp_path,
    )  # fmt: skip
    _assert_names_extra(result, "baselines")
    assert "--agent ppo" in result.stderr


def test_eval_of_an_sb3_model_without_sb3(tmp_path: Path) -> None:
    result = _run_without(
        ["stable_baselines3"], ["eval", "--model", "runs/ppo/model.zip"], tmp_path
    )
    _assert_names_extra(result, "baselines")


@pytest.mark.parametrize(
    "modules, extra_args, extra",
    [
        (["stable_baselines3"], ["--agents", "facl,dqn"], "baselines"),
        (["ray"], ["--agents", "facl", "--backend", "ray"], "ray"),
    ],
)
def test_bench_without_its_extras(
    tmp_path: Path, modules: list[str], extra_args: list[str], extra: str
) -> None:
    result = _run_without(
        modules,
        ["bench", "--env", "facl_nav/GoalSeeking-v1", "--steps", "10", "--eval-every", "10",
         "--out", str(tmp_path / "bench"), "--no-progress", *extra_args],
        tmp_path,
    )  # fmt: skip
    _assert_names_extra(result, extra)
    assert not (tmp_path / "bench").exists()  # refused before anything ran


def test_tune_without_optuna(tmp_path: Path) -> None:
    result = _run_without(
        ["optuna"],
        ["tune", "--env", "facl_nav/GoalSeeking-v1", "--agent", "facl", "--trials", "2",
         "--steps", "300", "--out", str(tmp_path / "tune"), "--no-progress"],
        tmp_path,
    )  # fmt: skip
    _assert_names_extra(result, "tune")
    assert not (tmp_path / "tune" / "study.db").exists()


def test_render_without_pygame(tmp_path: Path) -> None:
    result = _run_without(["pygame"], ["render", "--out", str(tmp_path / "f.png")], tmp_path)
    _assert_names_extra(result, "render")
    assert not (tmp_path / "f.png").exists()


def test_facl_trains_and_evaluates_with_no_extra_at_all(tmp_path: Path) -> None:
    """The core (FACL, the envs, the plots, its CSV log) needs none of the extras."""
    blocked = ["stable_baselines3", "torch", "pandas", "pygame", "tensorboard", "ray", "Box2D"]
    out = tmp_path / "facl"
    result = _run_without(
        blocked,
        ["train", "--env", "facl_nav/GoalSeeking-v1", "--steps", "300", "--eval-episodes", "2",
         "--out", str(out), "--no-progress"],
        tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    for name in ("model.npz", "monitor.csv", "trajectories.png", "summary.json"):
        assert (out / name).exists(), name
    result = _run_without(
        blocked, ["eval", "--model", str(out / "model.npz"), "--episodes", "2"], tmp_path
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "success" in result.stdout


def test_an_optional_module_missing_deep_inside_a_command_is_named(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Any command (whoever wrote it) that ends in an ImportError caused by a missing
    optional module gets the one-line answer, not the traceback."""
    from facl_nav.agents import commands

    def needs_tensorboard(args: object) -> int:
        try:
            raise ModuleNotFoundError("No module named 'tensorboard'", name="tensorboard")
        except ModuleNotFoundError as exc:
            raise ImportError("TensorBoard logging needs tensorboard") from exc

    monkeypatch.setattr(commands, "eval_command", needs_tensorboard)
    assert cli.main(["eval", "--agent", "rule", "--env", "facl_nav/GoalSeeking-v1"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'facl-nav[tensorboard]'" in err and "facl-nav eval" in err

    def broken(args: object) -> int:
        raise ModuleNotFoundError("No module named 'not_an_extra'", name="not_an_extra")

    monkeypatch.setattr(commands, "eval_command", broken)
    with pytest.raises(ModuleNotFoundError):  # not an optional module: a real bug, kept loud
        cli.main(["eval", "--agent", "rule", "--env", "facl_nav/GoalSeeking-v1"])


def test_the_all_extra_installs_every_extra_and_dev_adds_the_test_tools() -> None:
    EXTRAS = _extras()  # noqa: N806
    runtime = {"render", "baselines", "tensorboard", "bench", "ray", "box2d", "tune"}
    assert runtime | {"all", "test", "dev"} == set(EXTRAS)
    (all_line,) = EXTRAS["all"]
    assert all_line.startswith("facl-nav[")
    assert set(all_line[len("facl-nav[") : -1].split(",")) == runtime
    assert set(EXTRAS["dev"][0][len("facl-nav[") : -1].split(",")) == {"all", "test"}
    for _what, extra in cli.OPTIONAL_MODULES.values():
        assert extra in EXTRAS, extra


def test_makefile_runs_every_target_in_its_virtual_environment() -> None:
    """No target installs into, or runs with, the interpreter that made the venv."""
    makefile = (ROOT / "Makefile").read_text()
    recipes = [line.strip() for line in makefile.splitlines() if line.startswith("\t")]
    for line in recipes:
        if re.search(r"-m pip install|^\$\(PIP\)|-m pytest|facl_nav\.cli|ruff ", line):
            assert re.match(r"(SDL\S+ MPL\S+ )?\$\((VENV_PY|PIP|VENV)\)", line), line
    assert "PIP := $(VENV_PY) -m pip install" in makefile
    assert '$(PYTHON)" -m venv' in makefile
    torch_line = next(i for i, line in enumerate(recipes) if "torch==2.13.0" in line)
    dev_line = next(i for i, line in enumerate(recipes) if '".[dev]"' in line)
    assert torch_line < dev_line  # torch first, exactly 2.13.0 (the CPU wheel)


def test_ci_runs_the_readme_test_command() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    assert "make test" in ci
    readme = (ROOT / "README.md").read_text()
    assert "make test" in readme and "make train" in readme


def test_readme_names_the_extra_of_each_command() -> None:
    readme = (ROOT / "README.md").read_text()
    for extra in ("render", "baselines", "tensorboard", "ray", "tune", "all"):
        assert f"facl-nav[{extra}]" in readme, extra
