"""``facl-nav tune`` (issue 20): bad arguments, a tiny study that writes its files and
resumes, a crashing trial recorded as failed, the validation seeds; and TD3 through the
CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from facl_nav.cli import main

optuna = pytest.importorskip("optuna")

from facl_nav.evaluation import EVAL_SEED_BASE, eval_seeds, validation_seeds  # noqa: E402
from facl_nav.tune import study as tune_study  # noqa: E402

GOAL = "facl_nav/GoalSeeking-v1"


def _tune(out: Path, *extra: str, trials: int = 2) -> int:
    return main(
        ["tune", "--env", GOAL, "--agent", "facl", "--trials", str(trials), "--steps", "300",
         "--val-episodes", "2", "--out", str(out), "--no-progress", *extra]
    )  # fmt: skip


def _trials(out: Path) -> list:
    storage = f"sqlite:///{out.resolve() / 'study.db'}"
    return optuna.load_study(study_name=tune_study.STUDY_NAME, storage=storage).trials


@pytest.mark.parametrize(
    "change, message",
    [
        ({"--agent": "ddpg"}, "unknown agent 'ddpg'; allowed: facl, ppo, a2c, dqn, sac, td3"),
        ({"--env": "facl_nav/Nope-v0"}, "unknown env id 'facl_nav/Nope-v0'; allowed: facl_nav/"),
        ({"--steps": "2"}, "--steps 2 is below one evaluation: facl needs at least"),
        ({"--agent": "ppo", "--steps": "20"}, "--steps 20 is below one evaluation: ppo needs"),
        ({"--agent": "ppo", "--steps": "100"}, "--steps 100 is not a multiple of 8"),
        ({"--trials": "0"}, "--trials: expected a positive integer (>= 1), got 0"),
        ({"--seeds": "1"}, "--seeds: expected at least 2 training seeds per trial, got 1"),
    ],
)
def test_bad_arguments_exit_2_naming_what_is_allowed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change: dict, message: str
) -> None:
    args = {"--env": GOAL, "--agent": "facl", "--trials": "2", "--steps": "300"}
    args.update(change)
    argv = ["tune", *[x for kv in args.items() for x in kv], "--out", str(tmp_path / "t")]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1], err
    assert not (tmp_path / "t" / "study.db").exists()  # refused before anything ran


def test_a_tiny_study_writes_best_and_yaml_and_resumes(tmp_path: Path) -> None:
    out = tmp_path / "study"
    assert _tune(out) == 0
    best = json.loads((out / "best.json").read_text())
    assert best["agent"] == "facl" and best["env_id"] == GOAL
    assert best["trials_done"] == 2 and best["trial_states"] == {"COMPLETE": 2}
    assert set(best["best_params"]) >= {"theta", "s_p", "gamma", "lam", "beta0"}
    assert best["env_steps_used"] == 2 * 2 * 300  # trials x seeds x steps
    assert best["budget"] == {"steps_per_run": 300, "seeds_per_trial": 2,
                              "env_steps_per_trial": 600}  # fmt: skip
    assert best["command"].startswith("facl-nav tune --env facl_nav/GoalSeeking-v1")
    assert 0.0 <= best["best_value"] <= 1.01
    yml = (out / "facl.yml").read_text()
    assert f"{GOAL}:" in yml and "  theta:" in yml and "  n_timesteps: 300" in yml
    import yaml

    entry = yaml.safe_load(yml)[GOAL]
    assert entry["theta"] == pytest.approx(best["best_hyperparameters"]["theta"])
    # Again with --trials 3: one trial more, the first two kept.
    first = [(t.number, t.params) for t in _trials(out)]
    assert _tune(out, trials=3) == 0
    trials = _trials(out)
    assert len(trials) == 3 and [(t.number, t.params) for t in trials[:2]] == first
    assert json.loads((out / "best.json").read_text())["trials_done"] == 3
    assert _tune(out, trials=3) == 0  # nothing left to do
    assert len(_trials(out)) == 3


def test_a_trial_left_running_by_a_killed_run_is_run_again(tmp_path: Path) -> None:
    out = tmp_path / "study"
    assert _tune(out, trials=1) == 0
    config = tune_study.TuneConfig(env_id=GOAL, agent="facl", steps=300, out=str(out),
                                   val_episodes=2)  # fmt: skip
    study = tune_study.open_study(config)
    killed = study.ask()  # as a run killed in the middle of its trial leaves it
    killed.suggest_float("theta", 5.0, 200.0, log=True)
    assert _tune(out, trials=2) == 0
    trials = _trials(out)
    assert trials[1].state.name == "FAIL" and trials[1].user_attrs["interrupted"] is True
    assert trials[2].state.name == "COMPLETE"
    assert trials[2].params["theta"] == trials[1].params["theta"]  # the same point again
    assert json.loads((out / "best.json").read_text())["trials_done"] == 2


def test_a_crashing_trial_is_recorded_as_failed_and_the_study_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = tune_study.train_and_validate
    calls = []

    def crash_first(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("injected crash")
        return real(*args, **kwargs)

    monkeypatch.setattr(tune_study, "train_and_validate", crash_first)
    out = tmp_path / "study"
    assert _tune(out) == 0
    trials = _trials(out)
    assert [t.state.name for t in trials] == ["FAIL", "COMPLETE"]
    assert trials[0].user_attrs["error"]["type"] == "RuntimeError"
    assert "injected crash" in trials[0].user_attrs["error"]["message"]
    best = json.loads((out / "best.json").read_text())
    assert best["trials_done"] == 2 and best["best_trial"] == 1
    assert best["failed"] == [{"number": 0, "error": "injected crash"}]


def test_validation_seeds_are_neither_training_nor_evaluation_seeds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = tune_study.TuneConfig(env_id=GOAL, agent="facl", steps=300, out=str(tmp_path),
                                   seeds=5, val_episodes=50)  # fmt: skip
    val = set(validation_seeds(config.val_episodes))
    assert val.isdisjoint(config.train_seeds)
    assert max(config.train_seeds) < EVAL_SEED_BASE
    assert val.isdisjoint(eval_seeds(10_000))  # any evaluation the benchmark runs
    # And the trials are scored on them.
    seen: list[int] = []
    real = tune_study.evaluate

    def spy(envs, policy, seeds, *args, **kwargs):
        seen.extend(seeds)
        return real(envs, policy, seeds, *args, **kwargs)

    monkeypatch.setattr(tune_study, "evaluate", spy)
    small = tune_study.TuneConfig(env_id=GOAL, agent="facl", steps=30, out=str(tmp_path),
                                  val_episodes=2)  # fmt: skip
    tune_study.train_and_validate(small, {}, seed=0)
    assert set(seen) == {300_000, 300_001} and len(seen) == 2 * small.eval_points


def test_td3_trains_and_evaluates_through_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "td3"
    argv = ["train", "--agent", "td3", "--env", GOAL, "--steps", "300", "--eval-episodes", "1",
            "--out", str(out), "--no-progress", "--params", '{"learning_starts": 100}']  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["agent"] == "td3" and summary["params"]["algo"] == "td3"
    assert summary["params"]["hyperparameters"]["noise_std"] == 0.1
    assert main(["eval", "--model", str(out / "model.zip"), "--episodes", "1"]) == 0
    assert "success" in capsys.readouterr().out
