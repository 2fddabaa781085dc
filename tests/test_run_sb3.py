"""``facl-nav run`` of Stable-Baselines3 models (PPO, DQN) on the emulator, in the task they
learned: the model trained and saved by ``facl-nav train --agent ppo|dqn`` (its zip carries
the task in ``facl_nav.json``), driven with ``model.predict(obs, deterministic=True)``, the
stop sequence at the end; old models without the task, another task asked, another
observation layout, and SB3 not installed, each a clear exit 2."""

from __future__ import annotations

import json
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from helpers import STOP, packets_after_open

pytest.importorskip("stable_baselines3")

import facl_nav  # noqa: E402, F401 - registers the env ids
from facl_nav.agents import baselines  # noqa: E402
from facl_nav.agents.facl import FACL  # noqa: E402
from facl_nav.cli import main  # noqa: E402
from facl_nav.p2os import commands as p2os_commands  # noqa: E402
from facl_nav.p2os import interrupts  # noqa: E402
from facl_nav.p2os.emulator import P2OSEmulator, RobotModel  # noqa: E402
from facl_nav.p2os.env import task_config_of  # noqa: E402

pytestmark = pytest.mark.timeout(120)

ENV = "facl_nav/GoalSeeking-v1"
NOWHERE = "socket://127.0.0.1:1"  # nothing listens: a run that got there connected
#: Tiny runs: (algorithm, action variant, SB3 overrides).
TINY = {
    "ppo": ("continuous", {"n_envs": 1, "n_steps": 64, "batch_size": 64, "n_epochs": 2}),
    "dqn": ("discrete", {"learning_starts": 64, "train_freq": 16, "gradient_steps": 1}),
    "td3": ("continuous", {"learning_starts": 64, "train_freq": 16, "gradient_steps": 1}),
}


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A PPO (continuous), a DQN (discrete) and a TD3 model, 256 steps each, trained and saved by
    ``facl-nav train`` itself."""
    models = {}
    for algo, (action_type, params) in TINY.items():
        out = tmp_path_factory.mktemp(algo)
        code = main(
            ["train", "--agent", algo, "--env", ENV, "--steps", "256", "--seed", "0",
             "--out", str(out), "--eval-episodes", "0", "--no-progress",
             "--env-kwargs", json.dumps({"action_type": action_type}),
             "--params", json.dumps(params)]
        )  # fmt: skip
        assert code == 0
        models[algo] = out / "model.zip"
    interrupts.reset()
    return models


@pytest.fixture
def emulator() -> Iterator[P2OSEmulator]:
    emu = P2OSEmulator(RobotModel("open_field", start=(2.0, 2.0, 0.0)))
    emu.listen("127.0.0.1", 0)
    with emu:
        yield emu


def wait_until(predicate: Callable[[], bool], timeout: float = 3.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return False


def without_member(src: Path, dst: Path, member: str = baselines.META_MEMBER) -> Path:
    """A copy of the zip ``src`` without ``member`` (an SB3 model as model.save writes it)."""
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w") as b:
        for item in a.infolist():
            if item.filename != member:
                b.writestr(item, a.read(item.filename))
    return dst


# ----------------------------------------------------------------------------- saving


@pytest.mark.parametrize("algo", list(TINY))
def test_train_saves_the_task_inside_the_sb3_zip(trained: dict[str, Path], algo: str) -> None:
    path = trained[algo]
    assert baselines.model_kind(path) == "sb3"
    record = baselines.read_baseline_meta(path)
    action_type = TINY[algo][0]
    assert record["algo"] == algo and record["env_id"] == ENV and record["env_version"] == 1
    assert record["rescale_obs"] is True
    config = record["task_config"]
    assert config == gym.make(ENV, action_type=action_type).unwrapped.task_config
    assert config.action_type == action_type  # round-trips through the JSON
    assert task_config_of(path) == config
    # SB3 still reads the file as its own
    model = baselines.algorithm_class(algo).load(path, device="cpu")
    assert isinstance(model.action_space, gym.spaces.Discrete) == (action_type == "discrete")


def test_model_kind_reads_the_content_not_the_suffix(
    trained: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sb3_as_npz = tmp_path / "model.npz"
    sb3_as_npz.write_bytes(trained["ppo"].read_bytes())
    assert baselines.model_kind(sb3_as_npz) == "sb3"
    facl = FACL(gym.make(ENV), seed=0).save(tmp_path / "facl.npz")
    facl_as_zip = tmp_path / "facl.zip"
    facl_as_zip.write_bytes(facl.read_bytes())
    assert baselines.model_kind(facl_as_zip) == "facl"
    (tmp_path / "text.zip").write_text("not a model")
    assert baselines.model_kind(tmp_path / "text.zip") is None
    assert baselines.model_kind(tmp_path / "absent.zip") is None
    # run takes the renamed SB3 model as SB3 (its task is read, and checked) and the
    # renamed FACL model as FACL: each loads, and the task it learned refuses --version 0
    for model in (sb3_as_npz, facl_as_zip):
        code = main(["run", "--model", str(model), "--port", NOWHERE, "--goal", "1", "0",
                     "--version", "0"])  # fmt: skip
        err = capsys.readouterr().err
        assert code == 2, err
        assert f"{model} learned the task goal_seeking v1;" in err, err
        assert "version=0 (task_config has 1)" in err and "Traceback" not in err


# ----------------------------------------------------------------------------- running


@pytest.mark.parametrize("algo", list(TINY))
def test_run_drives_an_sb3_model_on_the_emulator_and_stops_it(
    trained: dict[str, Path],
    algo: str,
    emulator: P2OSEmulator,
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = main(
        ["run", "--model", str(trained[algo]), "--port", emulator.url, "--goal", "1", "0.5",
         "--steps", "6", "--quiet"]
    )  # fmt: skip
    out = capsys.readouterr()
    assert code in (0, 3), out.err
    record = json.loads(out.out.strip().splitlines()[-1])
    (episode,) = record["summary"]
    assert 1 <= episode["steps"] <= 6
    assert (
        record["task_config"]
        == baselines.read_baseline_meta(trained[algo])["task_config"].to_dict()
    )
    assert record["task_config"]["action_type"] == TINY[algo][0]
    assert record["model"] == {
        "kind": "sb3", "algo": algo, "env_id": ENV, "env_version": 1, "rescale_obs": True,
    }  # fmt: skip
    assert wait_until(lambda: not emulator.model.is_open)
    time.sleep(0.05)
    sent = packets_after_open(emulator)
    assert sent[-5:] == STOP, sent
    assert sent.count("CLOSE") == 1
    assert any(c.startswith(("VEL", "RVEL")) and not c.endswith(" 0") for c in sent), sent
    assert emulator.model.setpoint == (0.0, 0.0) and not emulator.model.enabled


def test_run_rescales_observations_as_in_training(trained: dict[str, Path]) -> None:
    policy = p2os_commands._load_policy(trained["ppo"])
    assert policy is not None and policy.kind == "sb3" and policy.rescale_obs
    env = gym.make("facl_nav/P2OS-v0", task_config=policy.config, port=NOWHERE, goal=(1, 0))
    try:
        assert p2os_commands._check_spaces(policy, env, trained["ppo"]) is None
        space = env.observation_space
        np.testing.assert_allclose(policy.rescale(space.high), np.ones(space.shape), atol=1e-6)
        np.testing.assert_allclose(policy.rescale(space.low), -np.ones(space.shape), atol=1e-6)
        # the policy acts on the rescaled observation (which the raw one would not give)
        space.seed(0)
        raw = [space.sample() for _ in range(8)]
        acted = [policy.predict(o, deterministic=True)[0] for o in raw]
        model = policy.model
        on_rescaled = [model.predict(policy.rescale(o), deterministic=True)[0] for o in raw]
        on_raw = [model.predict(o, deterministic=True)[0] for o in raw]
        np.testing.assert_allclose(acted, on_rescaled)
        assert not np.allclose(acted, on_raw)
    finally:
        env.close()


# ----------------------------------------------------------------------------- refusals


def test_an_sb3_model_without_its_task_is_refused_with_the_way_to_record_it(
    trained: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old = without_member(trained["dqn"], tmp_path / "old.zip")
    with pytest.raises(baselines.MissingTaskError):
        baselines.read_baseline_meta(old)
    for extra in ([], ["--task", "goal_seeking", "--version", "1"]):
        code = main(["run", "--model", str(old), "--port", NOWHERE, "--goal", "1", "0", *extra])
        err = capsys.readouterr().err
        assert code == 2, err
        assert "does not record the task it was trained on" in err
        assert "record_task(" in err and "Traceback" not in err
        assert "cannot open robot port" not in err  # nothing connected
    # next to the summary.json of its training, the message gives the values to record
    beside = without_member(trained["dqn"], trained["dqn"].with_name("old.zip"))
    main(["run", "--model", str(beside), "--port", NOWHERE, "--goal", "1", "0"])
    err = capsys.readouterr().err
    assert f"record_task({str(beside)!r}, 'dqn', {ENV!r}" in err
    assert "'action_type': 'discrete'" in err
    # recording it as the message says gives back the task the model learned
    record = baselines.record_task(beside, "dqn", ENV, env_kwargs={"action_type": "discrete"})
    assert baselines.read_baseline_meta(beside)["task_config"] == task_config_of(trained["dqn"])
    assert record["rescale_obs"] is True and record["algo"] == "dqn"
    # and recording a wrong one is refused (the spaces differ)
    with pytest.raises(baselines.BaselineFileError, match="acts on observations"):
        baselines.record_task(old, "dqn", ENV, env_kwargs={"include_raw_sonar": True})


@pytest.mark.parametrize(
    "extra, expected",
    [
        (["--version", "0"], "version=0 (task_config has 1)"),
        (["--task", "fused"], "task='fused' (task_config has 'goal_seeking')"),
        (["--env-kwargs", '{"action_type": "discrete"}'], "action_type='discrete'"),
        (["--env-kwargs", '{"goal_radius": 0.5}'], "goal_radius=0.5"),
    ],
)
def test_another_task_than_the_sb3_models_is_an_error_before_connecting(
    trained: dict[str, Path], extra: list[str], expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["run", "--model", str(trained["ppo"]), "--port", NOWHERE, "--goal", "1", "0",
                 *extra])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2, err
    assert "learned the task goal_seeking v1" in err and expected in err
    assert "Traceback" not in err


def test_another_observation_layout_is_an_error(
    trained: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tampered = without_member(trained["ppo"], tmp_path / "raw_sonar.zip")
    record = json.loads(zipfile.ZipFile(trained["ppo"]).read(baselines.META_MEMBER))
    record["task_config"]["include_raw_sonar"] = True  # 2 + 8 inputs; the model has 2
    with zipfile.ZipFile(tampered, "a") as archive:
        archive.writestr(baselines.META_MEMBER, json.dumps(record))
    code = main(["run", "--model", str(tampered), "--port", NOWHERE, "--goal", "1", "0"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "was trained for observations (2,)" in err and "(10,)" in err


def test_an_sb3_model_without_sb3_installed_names_the_extra(trained: dict[str, Path]) -> None:
    script = (
        "import sys; sys.modules['stable_baselines3'] = None\n"
        "from facl_nav.cli import main\n"
        f"sys.exit(main(['run', '--model', {str(trained['ppo'])!r}, '--port', {NOWHERE!r},"
        " '--goal', '1', '0']))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"facl-nav run: the SB3 model {trained['ppo']} needs")
    assert "'baselines' extra" in lines[0] and "stable_baselines3" in lines[0]
    assert "Traceback" not in proc.stderr


def test_p2os_help_epilogs_list_the_exit_codes(capsys: pytest.CaptureFixture[str]) -> None:
    for command, codes in p2os_commands.EXIT_CODES.items():
        with pytest.raises(SystemExit):
            main([command, "--help"])
        out = capsys.readouterr().out
        assert "exit codes:" in out and out.count("exit codes") == 1, command
        for code in codes:
            assert f" {code}  " in out, (command, code)
