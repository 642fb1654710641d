"""The results text written by the runs: the README's table of verdicts, data/README's provenance of the runs and the
engineering page's notebook times.

`python -m minilib.experiments.results_text` (`make results-text`) writes each between its two marker lines, from
`synthesis.paper_verdicts` and the committed benchmarks' results (the README), from the runs' manifests
(data/README) and from `benchmarks/notebook_times.py`'s record of the notebooks' executions (docs/engineering.md); the
prose around the markers is the authors'. With `--check` it writes nothing and exits 1 where
the committed text differs from what the runs give, which `make test` runs, so that a rerun that moves a number
cannot leave the text behind.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from minilib.experiments import synthesis
from minilib.experiments.store import RESULTS_DIR

REPO = RESULTS_DIR.parents[1]
BEGIN, END = "<!-- {} written by `make results-text` from the runs: do not edit by hand -->", "<!-- end of the {} -->"


def _coverage_paragraph() -> str:
    difference = json.loads((synthesis.BENCHMARK_RESULTS / "interval_coverage.json").read_text())["results"]
    rules_file = json.loads((synthesis.BENCHMARK_RESULTS / "verdict_rules_coverage.json").read_text())
    rules, windows = rules_file["results"], rules_file["settings"]["windows"]
    cover = lambda setting, method: f"{difference[setting][method]:.0%}"  # noqa: E731
    normal, runs = "normal, spreads 1 and 2, {} seeds", "the runs' residuals, their cells' quartile spreads, {} seeds"
    band = rules["all_windows_covered"]
    bootstrap = [cover(kind.format(n), "percentile_bootstrap") for kind in (normal, runs) for n in (3, 5)]
    welch = [cover(kind.format(n), "welch") for kind in (normal, runs) for n in (3, 5)]
    return (
        "How often each rule covers a known truth (`benchmarks/interval_coverage.py`, "
        "`benchmarks/verdict_rules_coverage.py`, simulated): a difference, the percentile bootstrap "
        f"{bootstrap[0]} at 3 seeds and {bootstrap[1]} at 5 on normal noise ({bootstrap[2]} and {bootstrap[3]} on the "
        f"runs' noise), Welch's {welch[0]} and {welch[1]} ({welch[2]} and {welch[3]}); all {windows} windows of a learning "
        f"curve at once, pointwise 95% intervals {band['pointwise 95%']:.0%}, the band "
        f"{band['band (Bonferroni over the windows)']:.0%}; a ratio of restricted times to a goal, "
        f"{rules['restricted_ratio']['coverage']:.0%}."
    )


def _interval(verdict: synthesis.Verdict) -> str:
    interval = verdict.interval
    text = f"{interval.estimate:.3g} [{interval.low:.3g}, {interval.high:.3g}]"
    return text + (f"; {verdict.sensitivity}" if verdict.sensitivity else "")


def _margin(verdict: synthesis.Verdict) -> str:
    unit = f"x{verdict.margin:g}" if verdict.interval.log_scale else f"{verdict.margin:.3g}"
    if verdict.kind == "larger":
        return f"larger: above {verdict.null:g} (the forest plot's unit {unit})"
    return f"{verdict.kind}: {'above -margin' if verdict.kind == 'as good as' else 'within +-margin'} (margin {unit})"


def cost_text(cause: synthesis.Cause) -> str:
    """A decisive test's cost in the unit that reads best: days, hours or minutes, or "made" for a test already run."""
    if cause.runs == 0:
        return "made"
    hours = cause.hours()
    if hours > 48:
        return f"{hours / 24:.0f} days"
    return f"{hours:.1f} h" if hours >= 1 else f"{hours * 60:.0f} min" if hours * 60 >= 1 else "under a minute"


def verdicts_table(verdicts: list[synthesis.Verdict]) -> str:
    """The README's table: every claim's interval, margin, verdict, verdict among all claims at once, and for every
    claim not reproduced its cause, decisive test and that test's cost on the course's laptop."""
    family = synthesis.family_verdicts(verdicts)
    lines = [
        _coverage_paragraph(),
        "",
        f"{len(verdicts)} claims are read here at 95%; were none of their effects real, chance alone would decide about "
        f'{synthesis.chance_verdicts(len(verdicts)):.1f} of them. The column "all at once" reads every claim at the '
        f"Bonferroni level over the {len(verdicts)} (`synthesis.family_verdicts`): "
        f"{sum(v != 'undecided' for v in family.values())} verdicts decide there, against "
        f"{sum(v.verdict != 'undecided' for v in verdicts)} one at a time. A cost is the "
        f"test's runs' median wall time on this project's runs over {synthesis.CORES} cores.",
        "",
        "| claim (notebook) | rule | estimate [95% interval] | verdict | all at once | reading "
        "| cause, as the evidence stands: decisive test (cost here) |",
        "|---|---|---|---|---|---|---|",
    ]
    for verdict in verdicts:
        cause = synthesis.cause_of(verdict) if verdict.reading != "reproduced" else None
        why = ""
        if cause is not None:
            cost = cost_text(cause)
            why = f"**{cause.kind}**: {cause.evidence}. Test: {cause.test} ({cost})"
            why += f". Would have falsified it: {cause.falsifier}" if cause.falsifier else ""
        lines.append(
            f"| {verdict.claim} ({verdict.notebook}) | {_margin(verdict)} | {_interval(verdict)} | {verdict.verdict} | "
            f"{family[verdict.claim]} | {verdict.reading} | {why} |"
        )
    return "\n".join(lines)


def provenance_table() -> str:
    """data/README's table: for each folder of results, its complete runs, seeds, commits, resumed runs, wall times
    and torch versions, read from the manifests."""
    lines = [
        "| folder | complete runs | seeds | commits (runs) | resumed | wall time a run, median [range] | torch |",
        "|---|---|---|---|---|---|---|",
    ]
    for folder in sorted({path.parent for path in RESULTS_DIR.rglob("*.json")}):
        manifests = [json.loads(path.read_text()) for path in sorted(folder.glob("*.json"))]
        complete = [m for m in manifests if m.get("status") == "complete"]
        if not complete:
            continue
        seeds = sorted({m["seed"] for m in complete})
        commits = Counter(m["git_commit"][:7] + ("-dirty" if m["git_commit"].endswith("-dirty") else "") for m in complete)
        minutes = np.array([m["wall_seconds"] for m in complete]) / 60
        torch = sorted({m["versions"]["torch"] for m in complete})
        lines.append(
            f"| `{folder.relative_to(REPO / 'data')}/` | {len(complete)} | {', '.join(map(str, seeds))} | "
            f"{', '.join(f'{c} ({n})' for c, n in commits.most_common())} | "
            f"{sum(len(m.get('sessions', [])) > 1 for m in complete)} | "
            f"{np.median(minutes):.1f} min [{minutes.min():.1f}, {minutes.max():.1f}] | {', '.join(torch)} |"
        )
    return "\n".join(lines)


def notebook_times_text() -> str:
    """The engineering page's sentence of each notebook's time at the course budget, from its own execution record."""
    record = json.loads((synthesis.BENCHMARK_RESULTS / "notebook_times.json").read_text())
    times = []
    for name, seconds in record["results"]["execution_seconds"].items():
        minutes, rest = divmod(round(seconds), 60)
        times.append(f"{name[:2]} {f'{minutes} min ' if minutes else ''}{rest} s")
    machine = record["machine"]
    return (  # indented: a continuation of the page's list item
        f"  At the course budget, read on {record['date'][:10]} from notebooks executed one at a time on a "
        f"{machine['cores']}-core {machine['cpu']} ({', '.join(machine['cpu_flags'])}): {', '.join(times)}."
    )


def _between_markers(text: str, name: str, body: str, path: Path) -> str:
    begin, end = BEGIN.format(name), END.format(name)
    if text.count(begin) != 1 or text.count(end) != 1:
        raise ValueError(f"{path} needs one line {begin!r} and one {end!r} around the {name}")
    head, rest = text.split(begin)
    return f"{head}{begin}\n{body}\n{end}{rest.split(end)[1]}"


def written(verdicts: list[synthesis.Verdict] | None = None) -> dict[Path, str]:
    """Each file's text with the generated parts as the runs give them now (`verdicts`: `synthesis.paper_verdicts()`)."""
    readme, data_readme, engineering = REPO / "README.md", REPO / "data" / "README.md", REPO / "docs" / "engineering.md"
    table = verdicts_table(synthesis.paper_verdicts() if verdicts is None else verdicts)
    return {
        readme: _between_markers(readme.read_text(), "results table", table, readme),
        data_readme: _between_markers(data_readme.read_text(), "provenance table", provenance_table(), data_readme),
        engineering: _between_markers(engineering.read_text(), "notebook times", notebook_times_text(), engineering),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m minilib.experiments.results_text", description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 where the committed text is stale")
    args = parser.parse_args(argv)
    stale = []
    for path, text in written().items():
        if path.read_text() != text:
            stale.append(path)
            if not args.check:
                path.write_text(text)
    if args.check and stale:
        print(f"stale: {', '.join(str(p.relative_to(REPO)) for p in stale)}: run make results-text and commit it")
        return 1
    print(
        "the results text is as the runs give it"
        if not stale
        else f"wrote {', '.join(str(p.relative_to(REPO)) for p in stale)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
