"""The command line explains itself: every ``--help`` exits 0 in plain text, describes every
option and shows its default; train, eval, bench, run and render list their exit codes
(issue 9, deliverable 4)."""

from __future__ import annotations

import argparse
import re

import pytest

from facl_nav.cli import build_parser, main

#: reST and Sphinx markup that has no place in terminal help.
MARKUP = re.compile(r"``|:(class|func|meth|mod|data|attr|exc|obj):`")


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


COMMANDS = sorted(_subparsers())


def test_every_command_is_there() -> None:
    assert {"train", "eval", "bench", "p2os-sim", "run", "render"} <= set(COMMANDS)


def _help(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


def test_top_level_help(capsys: pytest.CaptureFixture[str]) -> None:
    text = _help(capsys)
    assert not MARKUP.search(text)
    for command in COMMANDS:
        assert command in text


@pytest.mark.parametrize("command", COMMANDS)
def test_help_exits_0_in_plain_text_with_every_option_described_and_defaulted(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    text = _help(capsys, command)
    assert not MARKUP.search(text), MARKUP.search(text)
    parser = _subparsers()[command]
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        name = action.option_strings[-1] if action.option_strings else action.dest
        assert action.help and action.help.strip(), f"{command} {name} has no help"
        entry = _entry(text, action)
        if action.default not in (None, False, argparse.SUPPRESS) and action.option_strings:
            assert "default" in entry, f"{command} {name}: its default is not shown:\n{entry}"
            if isinstance(action.default, (int, float, str)) and not isinstance(
                action.default, bool
            ):
                shown = str(action.default)
                assert shown in entry or f"{action.default:,}" in entry, (name, entry)


def _entry(text: str, action: argparse.Action) -> str:
    """The lines of ``--help`` that describe ``action`` (its flag line and what follows,
    up to the next option)."""
    flag = action.option_strings[0] if action.option_strings else action.dest
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if re.match(rf"\s+{re.escape(flag)}\b", line):
            block = [line]
            for nxt in lines[i + 1 :]:
                if re.match(r"\s{2}-", nxt) or not nxt.startswith(" ") or not nxt.strip():
                    break
                block.append(nxt)
            return " ".join(" ".join(block).split())
    raise AssertionError(f"{flag} is not in the help")


@pytest.mark.parametrize("command", ["train", "eval", "bench", "run", "render"])
def test_exit_codes_are_listed_in_the_epilog(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    text = _help(capsys, command)
    assert "exit codes:" in text
    codes = text.split("exit codes:", 1)[1]
    assert re.search(r"^\s+0\s+\S", codes, re.M) and re.search(r"^\s+2\s+\S", codes, re.M)
    if command == "run":
        for code in ("1", "3", "4", "130"):
            assert re.search(rf"^\s+{code}\s+\S", codes, re.M), code


def test_train_steps_help_says_how_it_differs_from_make_train(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from pathlib import Path

    makefile = (Path(__file__).parents[1] / "Makefile").read_text()
    steps = re.search(r"^STEPS \?= (\d+)", makefile, re.M).group(1)
    text = _help(capsys, "train")
    entry = _entry(text, next(a for a in _subparsers()["train"]._actions if a.dest == "steps"))
    default = _subparsers()["train"].get_default("steps")
    assert str(default) == steps or f"make train uses {steps}" in entry, entry


def test_help_text_fits_the_terminal(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Descriptions, option help and epilogs are wrapped to the terminal (argparse's usage
    block and option flags, which cannot break a list of choices, are not checked)."""
    monkeypatch.setenv("COLUMNS", "100")
    for command in COMMANDS:
        text = _help(capsys, command)
        body = text.split("\n\n", 1)[1]  # after the usage block
        for line in body.splitlines():
            if re.match(r"\s*(-|\{)", line):
                continue  # an option's flags and choices, printed whole by argparse
            assert len(line) <= 100, (command, line)


@pytest.mark.parametrize("columns", [80, 120])
def test_help_paragraphs_wrap_to_the_terminal_not_to_the_source(
    columns: int, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A paragraph is wrapped as a whole: no line of it ends where the next line's first
    word would still have fitted (the source's own breaks, written at another width, left
    fragments such as "held-out" alone on a line at 80 columns)."""
    monkeypatch.setenv("COLUMNS", str(columns))
    width = columns - 2  # argparse's width
    row = re.compile(r"\s*\S+(?: \S+)*\s{2,}\S")
    for command in COMMANDS:
        text = _help(capsys, command)
        description = text.split("\n\n", 1)[1].split("\noptions:\n", 1)[0]
        lines = description.splitlines()
        for above, line in zip(lines, lines[1:]):
            if not above.strip() or not line.strip():
                continue
            indent = len(line) - len(line.lstrip())
            above_indent = len(above) - len(above.lstrip())
            hang = row.match(above)
            # a line goes on with the paragraph above: both flush left, or the line under
            # a table row's meaning (an indented line under a flush one is an example)
            continues = (indent == above_indent == 0) or (
                hang is not None and indent == hang.end() - 1
            )
            if not continues or row.match(line) or line.lstrip().startswith(("- ", "* ")):
                continue
            if above.rstrip().endswith("\\"):
                continue  # an example command's own continuation
            first = line.split()[0]
            assert len(above) + 1 + len(first) > width, (command, columns, above, line)
