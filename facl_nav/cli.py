"""The ``facl-nav`` command.

Each subcommand lives in the module that owns its job; this file only collects them.
A module contributes subcommands through a ``register(subparsers)`` function, and may
list their exit codes in ``EXIT_CODES`` (command name -> {code: meaning}), which become
the epilog of the command's ``--help``.

Every ``--help`` shows each option's default (:class:`HelpFormatter`). A command that
needs an optional dependency that is not installed (Stable-Baselines3, pygame, Ray,
TensorBoard, Optuna, ...) ends with one line naming the extra to install and exit code
:data:`EXIT_MISSING_EXTRA`, not a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
import textwrap
from typing import Any

#: Modules that contribute subcommands, in the order they appear in ``--help``.
COMMAND_MODULES = (
    "facl_nav.agents.commands",  # train, eval
    "facl_nav.bench.commands",  # bench
    "facl_nav.tune.commands",  # tune
    "facl_nav.p2os.commands",  # p2os-sim, run
    "facl_nav.envs.commands",  # render
)

#: Optional modules -> (what they are, the facl-nav extra that installs them).
OPTIONAL_MODULES: dict[str, tuple[str, str]] = {
    "stable_baselines3": ("Stable-Baselines3", "baselines"),
    "torch": ("PyTorch", "baselines"),
    "pandas": ("pandas", "baselines"),
    "pygame": ("pygame", "render"),
    "tensorboard": ("TensorBoard", "tensorboard"),
    "ray": ("Ray", "ray"),
    "Box2D": ("Box2D", "box2d"),
    "optuna": ("Optuna", "tune"),
}
#: Exit code of a command stopped because an optional dependency is not installed (the
#: code argparse gives to bad arguments: the command cannot run as asked).
EXIT_MISSING_EXTRA = 2


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` with each option's default, and the author's line breaks kept.

    An option's help gets " (default: X)" unless it already says "default", its default
    is None (its help says what None means) or it is a flag (default off). Descriptions
    and epilogs keep their line breaks (lists and tables stay lists and tables); a line
    longer than the terminal is wrapped under its own indent.
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (
            "default" in text
            or action.default is None
            or action.default is argparse.SUPPRESS
            or isinstance(action.default, bool)
            or not action.option_strings
        ):
            return text
        return super()._get_help_string(action)

    def _split_lines(self, text: str, width: int) -> list[str]:
        """An option's help, wrapped without breaking words at hyphens (start-goal)."""
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        """Wrap each paragraph to ``width``: a paragraph's source lines are joined first,
        so that a text written at one width reads at any. Deliberate breaks stay: blank
        lines, each row of a ``term  meaning`` table and each ``- `` item start a new
        paragraph, and an indented line that is neither (an example command) is kept as
        it is. A row wraps under its meaning, an item under its text; words are never
        broken, not even at hyphens (--eval-every)."""
        lines: list[str] = []
        for lead, hang, body in _paragraphs(text):
            if body is None:
                lines.append("")
            elif lead and not hang:
                lines.append(indent + lead + body)  # verbatim
            else:
                lines += textwrap.wrap(
                    body,
                    width,
                    initial_indent=indent + lead,
                    subsequent_indent=indent + lead + hang,
                    break_long_words=False,
                    break_on_hyphens=False,
                )
        return "\n".join(lines)


#: A row of a ``term  meaning`` table: a term of one or more words, then two spaces or more.
_TABLE_ROW = re.compile(r"\S+(?: \S+)*\s{2,}(?=\S)")


def _paragraphs(text: str) -> list[tuple[str, str, str | None]]:
    """The paragraphs of a help text as ``(lead, hang, body)``: the first line's indent,
    the further indent of its wrapped lines and the words joined; ``("", "", None)`` a
    blank line. A line continues the paragraph above when it is indented as that
    paragraph's wrapped lines are, is neither a table row nor an item, and the paragraph
    is not an indented line kept verbatim (``lead`` but no ``hang``)."""
    out: list[tuple[str, str, str | None]] = []
    for line in text.splitlines():
        body = line.lstrip()
        if not body:
            out.append(("", "", None))
            continue
        lead = line[: len(line) - len(body)]
        row = _TABLE_ROW.match(body)
        item = body.startswith(("- ", "* "))
        if out and not (row or item):
            above_lead, above_hang, above = out[-1]
            if above is not None and lead == above_lead + above_hang and (above_hang or not lead):
                out[-1] = (above_lead, above_hang, above + " " + body)
                continue
        out.append((lead, " " * row.end() if row else "  " if item else "", body))
    return out


class _Parser(argparse.ArgumentParser):
    """A subcommand's parser: :class:`HelpFormatter` unless the command chose another."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)


def exit_codes_epilog(codes: dict[int, str]) -> str:
    """The ``--help`` epilog listing a command's exit codes, one a line."""
    return "exit codes:\n" + "\n".join(f"  {code:>3}  {what}" for code, what in codes.items())


def _module_exit_codes(module: Any) -> dict[str, dict[int, str]]:
    """``module.EXIT_CODES``; for the P2OS commands, their ``RUN_EXIT_CODES`` for ``run``."""
    codes = dict(getattr(module, "EXIT_CODES", {}))
    if "run" not in codes and isinstance(getattr(module, "RUN_EXIT_CODES", None), dict):
        codes["run"] = module.RUN_EXIT_CODES
    return codes


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="facl-nav",
        description="FACL navigation for the Pioneer P2-DX. Run 'facl-nav COMMAND --help'"
        " for a command's options, their defaults and its exit codes.",
        formatter_class=HelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # the module itself is not there (yet)
                continue
            raise
        module.register(sub)
        for command, codes in _module_exit_codes(module).items():
            command_parser = sub.choices.get(command)
            if command_parser is not None and not command_parser.epilog:
                command_parser.epilog = exit_codes_epilog(codes)
    return parser


def missing_extra(exc: BaseException) -> tuple[str, str, str] | None:
    """(module, what it is, extra) of the optional module whose absence caused ``exc`` (a
    ModuleNotFoundError, or an error raised from one), or None."""
    seen: set[int] = set()
    error: BaseException | None = exc
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        if isinstance(error, ModuleNotFoundError) and error.name:
            top = error.name.split(".")[0]
            if top in OPTIONAL_MODULES:
                return (top, *OPTIONAL_MODULES[top])
        error = error.__cause__ or error.__context__
    return None


def missing_extra_message(command: str | None, module: str, what: str, extra: str) -> str:
    """The one line printed when ``command`` needs ``module`` and it is not installed."""
    prefix = f"facl-nav {command}" if command else "facl-nav"
    return (
        f"{prefix}: this needs {what} (the Python module {module!r}), which is not"
        f" installed. Install the {extra!r} extra: pip install 'facl-nav[{extra}]'"
        " (or everything: pip install 'facl-nav[all]')"
    )


def require_extra(module: str, command: str, needed_for: str = "this") -> None:
    """Return if the optional ``module`` (a key of :data:`OPTIONAL_MODULES`) can be
    imported; else print the missing-extra line for ``command`` (``needed_for`` says what
    needs it, e.g. "--agent ppo") and exit with :data:`EXIT_MISSING_EXTRA`."""
    import importlib.util

    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        found = False
    if found:
        return
    what, extra = OPTIONAL_MODULES[module]
    print(
        f"facl-nav {command}: {needed_for} needs {what} (the Python module {module!r}),"
        f" which is not installed. Install the {extra!r} extra: pip install"
        f" 'facl-nav[{extra}]' (or everything: pip install 'facl-nav[all]')",
        file=sys.stderr,
    )
    raise SystemExit(EXIT_MISSING_EXTRA)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except ImportError as exc:
        found = missing_extra(exc)
        if found is None:
            raise
        print(missing_extra_message(args.command, *found), file=sys.stderr)
        return EXIT_MISSING_EXTRA


if __name__ == "__main__":
    sys.exit(main())
