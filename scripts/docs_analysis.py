"""The documentation's convergence-analysis tables, from ``scilc analyze --json``.

    python scripts/docs_analysis.py [NAME ...]

For each table of ``docs/learning.md`` (``TABLES``: a name, then its rows),
run every row's ``scilc analyze ... --json`` and write
``docs/data/analysis/NAME.json``: per row its key, the command that produced
it and the object it printed. The page's ``scilc-analysis-table`` directive
(``docs/scilc_study_tables.py``) renders the tables from these files;
nothing in them is typed by hand. The table ``examples`` runs the examples
whose numbers the page gives (``EXAMPLES``) and writes each one's ``--json``
to ``docs/data/examples/NAME.json`` (with its time, ``wall_s``).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "data" / "analysis"
PANDA = ["--scenario", "scenarios/panda_circle.yaml"]
MODEL = ["--learning-rates", "1"]  # the model-based laws' own update (m = 0)

# table -> row key -> the arguments of `scilc analyze`
TABLES: dict[str, dict[str, list[str]]] = {
    "sim1_methods": {
        "stretch": ["sim1", "--method", "stretch"],
        "zero-fill": ["sim1", "--method", "zero-fill"],
    },
    "sim2_laws": {
        "paper impedance-inverse": ["sim2", "--law", "impedance-inverse"],
        "paper eq27": ["sim2", "--law", "eq27"],
        "panda impedance-inverse": ["sim2", *PANDA, "--law", "impedance-inverse"],
        "panda eq27": ["sim2", *PANDA, "--law", "eq27"],
    },
    "model_laws": {
        "paper norm-optimal": ["sim2", "--law", "norm-optimal", *MODEL],
        **{
            f"paper norm-optimal f {f}": [
                "sim2",
                "--law",
                "norm-optimal",
                *MODEL,
                "--model-gain-factor",
                f,
            ]
            for f in ["0.4", "0.5", "0.8", "1.2", "1.5", "2"]
        },  # fmt: skip
        "paper gradient": ["sim2", "--law", "gradient", *MODEL],
        "paper inverse": ["sim2", "--law", "inverse", *MODEL],
        "paper norm-optimal zero-fill": [
            "sim2",
            "--law",
            "norm-optimal",
            *MODEL,
            "--method",
            "zero-fill",
        ],  # fmt: skip
        "panda norm-optimal": ["sim2", *PANDA, "--law", "norm-optimal", *MODEL],
        "sim1 norm-optimal": ["sim1", "--law", "norm-optimal", *MODEL],
        "sim1 inverse": ["sim1", "--law", "inverse", *MODEL],
    },
}


EXAMPLES = {"second_order_pace": ["--iterations", "60", "--seeds", "5"]}


def run_example(name: str, arguments: list[str]) -> Path:
    path = ROOT / "docs" / "data" / "examples" / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    started = time.perf_counter()
    subprocess.run(
        [sys.executable, f"examples/{name}.py", *arguments, "--json", str(path)],
        cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL,
    )  # fmt: skip
    data = json.loads(path.read_text())
    data["command"] = shlex.join(["python", f"examples/{name}.py", *arguments])
    data["wall_s"] = round(time.perf_counter() - started, 1)
    path.write_text(json.dumps(data, indent=1) + "\n")
    return path


def analyze(arguments: list[str]) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, "-m", "scilc_drake.app.cli", "analyze", *arguments, "--json"],
        cwd=ROOT, env=env, check=True, capture_output=True, text=True,
    )  # fmt: skip
    return json.loads(done.stdout)


def write_table(name: str) -> Path:
    rows = []
    for key, arguments in TABLES[name].items():
        started = time.perf_counter()
        result = analyze(arguments)
        command = shlex.join(["scilc", "analyze", *arguments, "--json"])
        print(f"{name}: {command} ({time.perf_counter() - started:.0f} s)")
        rows.append({"key": key, "command": command, "result": result})
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{name}.json"
    data = {"generated_by": "python scripts/docs_analysis.py", "rows": rows}
    path.write_text(json.dumps(data, indent=1) + "\n")
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    choices = [*TABLES, "examples"]
    parser.add_argument("names", nargs="*", help=f"tables (default: all of {choices})")
    args = parser.parse_args()
    unknown = sorted(set(args.names) - set(choices))
    if unknown:
        print(f"docs_analysis: no table {unknown[0]!r}", file=sys.stderr)
        return 2
    for name in args.names or choices:
        if name == "examples":
            for example, arguments in EXAMPLES.items():
                print(run_example(example, arguments).relative_to(ROOT))
        else:
            print(write_table(name).relative_to(ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
