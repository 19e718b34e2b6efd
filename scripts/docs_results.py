"""The documentation's results pages, generated from the studies' own outputs.

    python scripts/docs_results.py [--run] [NAME ...]

For each shipped study (``studies/NAME.yaml``; default: every one whose
output exists), copy what its command wrote -- the report (its numbers read
back from ``runs.parquet`` by the command itself), the figures it shows and
``runs.csv`` -- into ``docs/data/studies/NAME/``, and write
``docs/results/study-NAME.md``, a page that includes the report. The sweeps
are read from ``results/sweeps/NAME/`` (``scilc sweep``), ``robustness`` from
``results/robustness/`` (``scilc robustness``, its ``robustness.md``) and
``reproduce`` from ``results/`` (``make demo``'s ``scilc reproduce``, its
``report.md``). ``iterations.csv`` (one row per run x iteration) is
published too for the studies in ``WITH_ITERATIONS`` (the methods page reads
per-trial figures from it). ``--run`` runs the command first (a sweep or robustness run
before keeps its finished cells). The single runs a page quotes
(``SINGLE_RUNS``, e.g. ``panda_realistic``) are published as
``docs/data/runs/NAME.json``, the run's metrics
(:mod:`scilc_drake.core.metrics`), for the role ``scilc-run``. Nothing in
these pages is typed by hand.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = ROOT / "results" / "sweeps"
DATA = ROOT / "docs" / "data" / "studies"
PAGES = ROOT / "docs" / "results"
RESULTS = ROOT / "results"
# studies with a command of their own: (folder, report, the command's words)
OWN_COMMANDS = {
    "reproduce": (RESULTS, "report.md", ["reproduce", "--out", str(RESULTS), "--force"]),
    "robustness": (RESULTS / "robustness", "robustness.md",
                   ["robustness", "--out", str(RESULTS / "robustness"), "--resume"]),
}  # fmt: skip

# single runs a page quotes (no study holds them): their folder, the command
# that makes it; published as docs/data/runs/NAME.json (the run's
# metrics, scilc_drake.core.metrics, and its summary)
SINGLE_RUNS = {
    "panda_realistic": ["sim2", "--scenario", "panda_realistic", "--iterations",
                        "20", "--out", str(RESULTS / "panda_realistic"), "--force"],
}  # fmt: skip
RUNS_DATA = ROOT / "docs" / "data" / "runs"
# studies whose per-iteration table the docs read (docs/learning.md: the first
# trial's factor of max_force); the others' would only make the repository bigger
WITH_ITERATIONS = {"model_error", "model_laws"}
TITLES = {
    "reproduce": "The paper reproduced: `scilc reproduce`",
    "robustness": "Robustness: `scilc robustness`",
}


class MissingOutputError(Exception):
    """A file the study's command should have written is not there."""


def run_folder(name: str) -> Path:
    words = SINGLE_RUNS[name]
    return Path(words[words.index("--out") + 1])


def publish_run(name: str) -> Path:
    """A single run's metrics (and its summary) for the pages that quote it:
    ``docs/data/runs/NAME.json``, the metrics as top-level fields (what the
    role ``scilc-run`` reads)."""
    import json

    from scilc_drake.core.metrics import METRICS, run_metrics

    words = SINGLE_RUNS[name]
    if not (run_folder(name) / "summary.json").is_file():
        raise MissingOutputError(
            f"{run_folder(name) / 'summary.json'} is missing: run it first (--run)"
        )
    summary = json.loads((run_folder(name) / "summary.json").read_text())
    RUNS_DATA.mkdir(parents=True, exist_ok=True)
    published = {
        "command": " ".join(["scilc", *words[: words.index("--out")]]),
        **run_metrics(summary["iterations"], list(METRICS)),
        "summary": summary,
    }
    path = RUNS_DATA / f"{name}.json"
    path.write_text(json.dumps(published, indent=1) + "\n")
    return path


def shipped() -> list[str]:
    return sorted(p.stem for p in (ROOT / "studies").glob("*.yaml"))


def source_of(name: str) -> tuple[Path, str]:
    """(the folder the study's command wrote, its report's file name)."""
    if name in OWN_COMMANDS:
        return OWN_COMMANDS[name][:2]
    return SWEEPS / name, "report.md"


def run(name: str) -> None:
    if name in SINGLE_RUNS:
        words = SINGLE_RUNS[name]
    elif name in OWN_COMMANDS:
        words = OWN_COMMANDS[name][2]
    else:
        words = ["sweep", str(ROOT / "studies" / f"{name}.yaml"), "--out",
                 str(SWEEPS / name)]  # fmt: skip
    subprocess.run(
        [sys.executable, "-m", "scilc_drake.app.cli", *words, "--quiet"], check=True
    )


def publish(name: str) -> Path:
    """Copy what the study's command wrote into ``docs/data/studies/NAME/``
    (every file checked first, built beside and swapped in, so a failure
    leaves the published copy as it was) and write its page."""
    source, report_name = source_of(name)
    if not (source / report_name).is_file():
        raise MissingOutputError(
            f"{source / report_name} is missing: run the study first"
        )
    report = (source / report_name).read_text()
    files = re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", report)
    files += ["runs.csv"] + (["iterations.csv"] if name in WITH_ITERATIONS else [])
    for file in files:
        if Path(file).is_absolute() or ".." in Path(file).parts:
            raise MissingOutputError(f"{source / report_name} names {file}, outside it")
        if not (source / file).is_file():
            raise MissingOutputError(
                f"{source / file} is missing: the study is not whole"
            )
    target = DATA / name
    building = DATA / f".{name}.building"
    if building.exists():
        shutil.rmtree(building)
    building.mkdir(parents=True)
    (building / "report.md").write_text(report)
    for file in files:
        shutil.copy2(source / file, building / file)
    if target.exists():
        shutil.rmtree(target)
    building.rename(target)
    runs = f"; the runs, one row each: [runs.csv](../data/studies/{name}/runs.csv)"
    command = (
        f"scilc {name}" if name in OWN_COMMANDS else f"scilc sweep studies/{name}.yaml"
    )
    # the sweeps' pages are study-NAME (studies.md lists them by a glob); the
    # two studies with a command of their own have pages of their own
    page = PAGES / (f"{name}.md" if name in OWN_COMMANDS else f"study-{name}.md")
    page.write_text(
        f"# {TITLES.get(name, f'Study `{name}`')}\n\n"
        f"Generated by `scripts/docs_results.py` from what `{command}` wrote: "
        f"its `{report_name}` (numbers read back from the runs' own files) and "
        f"figures{runs}.\n\n"
        f"```{{include}} ../data/studies/{name}/report.md\n"
        f":relative-images:\n:heading-offset: 1\n```\n"
    )
    return page


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="study names (default: every one run)")
    parser.add_argument("--run", action="store_true", help="run each sweep first")
    args = parser.parse_args()
    names = args.names or [
        n for n in shipped() if (source_of(n)[0] / source_of(n)[1]).is_file()
    ] + [n for n in SINGLE_RUNS if (run_folder(n) / "summary.json").is_file()]
    unknown = sorted(set(names) - set(shipped()) - set(SINGLE_RUNS))
    if unknown:
        print(f"docs_results: no shipped study {unknown[0]!r}", file=sys.stderr)
        return 2
    for name in names:
        if args.run:
            run(name)
        try:
            page = publish_run(name) if name in SINGLE_RUNS else publish(name)
        except MissingOutputError as error:
            print(f"docs_results: {error}", file=sys.stderr)
            return 2
        print(page.relative_to(ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
