"""FACL against SB3 PPO and DQN on the three tasks: run the recorded comparison, record it.

Two steps (the first is the long one)::

    python benchmarks/bench_compare.py run --out bench_out/compare      # facl-nav bench ...
    python benchmarks/bench_compare.py record --out bench_out/compare   # RESULTS.md section

``run`` executes :data:`COMMAND` (resumable: run it again after an interruption).
``record`` draws the PNG plots into ``benchmarks/results/bench_compare/`` and writes the
section between the ``bench_compare`` markers at the end of ``benchmarks/RESULTS.md``
(appending it the first time), from ``summary.json``: whatever the numbers are, followed by
the hand-written reading in ``benchmarks/bench_compare_notes.md`` (update it when the
numbers change).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from facl_nav.bench.plots import write_plots
from facl_nav.bench.report import render_markdown

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "RESULTS.md"
PLOTS_DIR = HERE / "results" / "bench_compare"
NOTES = HERE / "bench_compare_notes.md"
START = "<!-- bench_compare:start (written by benchmarks/bench_compare.py record) -->"
END = "<!-- bench_compare:end -->"
HEADING = "## FACL against PPO and DQN (facl-nav bench)"

#: The recorded comparison; ``{out}`` is replaced by ``--out``. ``all-v0``: the paper's
#: rewards, the envs the recorded numbers were measured on (``all`` is now the latest
#: version of each behaviour).
COMMAND = (
    "facl-nav bench --env all-v0 --agents facl,ppo,dqn --seeds 5 --steps 40000 "
    "--eval-every 4000 --eval-episodes 10 --out {out} --workers 2"
)

INTRO = """\
FACL (continuous action variant, the paper's parameters) against Stable-Baselines3 PPO and
DQN (hyperparameters and action variants: `facl_nav/agents/baselines.py`), same envs,
training seeds 0-4, env-step budget, and 10 held-out evaluation episodes (evaluation seeds
1000000-1000009, deterministic policies) every 4000 steps. Wall time is training time only
(evaluation excluded), one torch thread per run, two runs at a time on the machine's two
cores, shared with other work: compare wall times with care. Full report with all tables:
`facl-nav bench` writes `report.md` next to `summary.json`; raw per-run JSON is not kept
in the repository.
"""


def _shrink_png(path: Path) -> None:
    """Re-save a plot with a 256-colour palette (a third of the size, same look)."""
    from PIL import Image

    with Image.open(path) as img:
        dpi = img.info.get("dpi")  # kept: the plots are drawn at 150 dpi
        small = img.convert("RGB").quantize(colors=256)
    small.save(path, optimize=True, **({"dpi": dpi} if dpi else {}))


def run(out: str) -> int:
    """Execute the recorded command."""
    from facl_nav.cli import main

    argv = shlex.split(COMMAND.format(out=out))[1:]
    return main(argv)


def record(out: str) -> None:
    """Copy the plots and write the RESULTS.md section from ``out/summary.json``."""
    src = Path(out)
    summary = json.loads((src / "summary.json").read_text(encoding="utf-8"))
    PLOTS_DIR.mkdir(parents=True, exist_ok=True)
    plots = write_plots(summary, PLOTS_DIR)  # drawn anew from the summary's numbers
    for path in plots:
        _shrink_png(path)
    body = render_markdown(
        summary,
        plots,
        title="FACL against PPO and DQN (facl-nav bench)",
        level=2,
        image_dir="results/bench_compare/",
    )
    body = body.replace("## FACL against PPO and DQN (facl-nav bench)\n\n", "", 1)
    parts = [START, HEADING, "", INTRO]
    if NOTES.exists():  # hand-written reading of this recording's numbers
        parts += [NOTES.read_text(encoding="utf-8").strip(), ""]
    section = "\n".join([*parts, body.strip(), END])
    text = RESULTS.read_text(encoding="utf-8") if RESULTS.exists() else "# Recorded results\n"
    RESULTS.write_text(replace_section(text, section), encoding="utf-8")
    print(f"wrote the bench_compare section of {RESULTS} and {len(plots)} plot(s)")


def replace_section(text: str, section: str) -> str:
    """``text`` with its bench_compare section replaced by ``section`` (appended if absent).

    The section starts at the start marker or, if an edit elsewhere lost that line, at its
    heading; it ends at the end marker. Every earlier copy is removed.
    """
    while END in text:
        end = text.index(END) + len(END)
        start = text.rfind(START, 0, end)
        if start < 0:
            start = text.rfind(HEADING, 0, end)
        if start < 0:
            break
        before, after = text[:start].rstrip("\n"), text[end:].lstrip("\n")
        text = before + ("\n\n" + after if after else "\n")
    return text.rstrip("\n") + "\n\n" + section + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("step", choices=("run", "record"))
    parser.add_argument("--out", default="bench_out/compare", help="bench output directory")
    args = parser.parse_args(argv)
    if args.step == "run":
        return run(args.out)
    record(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
