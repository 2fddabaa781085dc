"""One ``--scenario`` everywhere (issue 22): a name, a map family or a scenario file, and a
one-line error with exit 2 for anything else, in every command."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from facl_nav.bench.runner import RunSpec, env_kwargs_for
from facl_nav.cli import main

SCENARIO = {
    "bounds": [0, 0, 8, 6],
    "obstacles": [[[3, 2], [4, 2], [4, 4], [3, 4]]],
    "start": [1, 3, 0],
    "goal": [7, 3],
}
COMMANDS = {
    "train": ["train", "--env", "facl_nav/FusedNavigation-v1", "--steps", "10"],
    "eval": ["eval", "--agent", "rule", "--env", "facl_nav/FusedNavigation-v1"],
    "render": ["render"],
    "bench": ["bench", "--envs", "facl_nav/FusedNavigation-v1", "--agents", "rule", "--out", "x"],
    "p2os-sim": ["p2os-sim"],
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_command_refuses_a_bad_scenario_in_one_line(command, tmp_path: Path, capsys):
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps({**SCENARIO, "bounds": [0, 0, 8]}))
    cases = [
        ("moon", "unknown scenario 'moon'; allowed: open_field"),
        (str(tmp_path / "missing.json"), "does not exist"),
        (str(broken), "bounds must be 4 finite numbers"),
    ]
    for text, words in cases:
        with pytest.raises(SystemExit) as exc:
            main([*COMMANDS[command], "--scenario", text])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert f"argument --scenario: {'' if text == 'moon' else 'scenario file'}" in err
        assert words in err and "Traceback" not in err
        assert len([line for line in err.splitlines() if "error:" in line]) == 1


def test_eval_drives_on_a_scenario_file(tmp_path: Path, capsys):
    path = tmp_path / "block.json"
    path.write_text(json.dumps(SCENARIO))
    out = tmp_path / "m.json"
    code = main([*COMMANDS["eval"], "--scenario", str(path), "--episodes", "1", "--json", str(out)])
    assert code == 0
    record = json.loads(out.read_text())
    assert record["episodes"] == 1
    assert "success" in capsys.readouterr().out


def test_a_benchmark_run_carries_the_files_map_itself():
    text = json.dumps(SCENARIO, sort_keys=True)
    spec = RunSpec("facl_nav/FusedNavigation-v1", "rule", 0, 8, 8, 1, scenario=text)
    assert env_kwargs_for(spec)["scenario"] == SCENARIO
    named = RunSpec("facl_nav/FusedNavigation-v1", "rule", 0, 8, 8, 1, scenario="office")
    assert env_kwargs_for(named)["scenario"] == "office"


def test_render_draws_a_scenario_file(tmp_path: Path, capsys):
    pytest.importorskip("pygame")
    path = tmp_path / "block.json"
    path.write_text(json.dumps(SCENARIO))
    out = tmp_path / "frame.png"
    assert main(["render", "--scenario", str(path), "--out", str(out)]) == 0
    assert out.stat().st_size > 1000
