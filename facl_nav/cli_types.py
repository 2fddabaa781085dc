"""Parsers shared by the ``type=`` of the ``facl-nav`` subcommands' arguments."""

from __future__ import annotations

import argparse


def int_at_least(text: str, minimum: int, expected: str, expected_bound: str | None = None) -> int:
    """``text`` as an integer >= ``minimum``, for an argparse type.

    Anything else is an :class:`argparse.ArgumentTypeError`: "expected {expected}, got
    'text'" for a non-integer, "expected {expected_bound}, got value" (``expected_bound``
    defaults to ``expected``) for an integer below ``minimum``.
    """
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"expected {expected_bound or expected}, got {value}")
    return value


class ScenarioFile(dict):
    """A scenario read from a JSON file by :func:`scenario_arg`: the plain data an env's
    ``scenario=`` takes, with :attr:`source`, the path as given (for a command line that
    reproduces the run)."""

    source: str = ""


def scenario_arg(text: str) -> str | ScenarioFile:
    """The ``--scenario`` of every command: a scenario name (a fixed map of
    :data:`~facl_nav.envs.scenarios.SCENARIO_DATA`), a map family drawn anew at each reset
    (``random``, ``indoor``), or a ``.json`` file of a scenario (read and checked here).
    Anything else is an :class:`argparse.ArgumentTypeError` saying what is allowed."""
    import json
    from pathlib import Path

    from facl_nav.envs.scenarios import SCENARIOS, ScenarioError, get_scenario

    if not text.endswith(".json"):
        if text not in SCENARIOS:
            raise argparse.ArgumentTypeError(
                f"unknown scenario {text!r}; allowed: {', '.join(SCENARIOS)}, or a scenario "
                "file NAME.json"
            )
        return text
    try:
        data = json.loads(Path(text).read_text())
    except FileNotFoundError:
        raise argparse.ArgumentTypeError(f"scenario file {text!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise argparse.ArgumentTypeError(f"cannot read scenario file {text!r}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(
            f"scenario file {text!r} is not valid JSON: {exc}"
        ) from None
    if not isinstance(data, dict):
        raise argparse.ArgumentTypeError(
            f"scenario file {text!r} holds a {type(data).__name__}; a scenario is a JSON "
            "object with bounds, obstacles, start, goal"
        )
    try:
        get_scenario(data)
    except (ScenarioError, TypeError, ValueError) as exc:
        raise argparse.ArgumentTypeError(f"scenario file {text!r}: {exc}") from None
    scenario = ScenarioFile(data)
    scenario.source = text
    return scenario


def fixed_scenario_arg(text: str) -> str | ScenarioFile:
    """:func:`scenario_arg` for a command that serves one fixed map (``p2os-sim``): the map
    families drawn anew at each reset are refused too."""
    from facl_nav.envs.scenarios import GENERATED, SCENARIO_DATA

    if text in GENERATED:
        raise argparse.ArgumentTypeError(
            f"unknown scenario {text!r} here: it draws a new map at every reset, and this "
            f"command serves one fixed map; allowed: {', '.join(SCENARIO_DATA)}, or a "
            "scenario file NAME.json"
        )
    return scenario_arg(text)


def scenario_text(scenario: str | dict | None) -> str | None:
    """What to write on a command line for a :func:`scenario_arg` value."""
    if isinstance(scenario, ScenarioFile):
        return scenario.source
    return scenario if scenario is None or isinstance(scenario, str) else None
