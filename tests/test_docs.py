"""The documentation (README.md and docs/) against the code: every command
it shows is one the parser accepts, every figure it shows exists, every
example script it cites exists (tests/test_examples.py runs each one), and
the README stays a front door."""

import re
import shlex
from pathlib import Path

import pytest

from scilc_drake.app import cli_parser, learn
from scilc_drake.app.cli_common import UsageError

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
PAGES = [page for page in PAGES if "_build" not in page.parts]
FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)
SYNOPSIS = re.compile(r"[\[\]{}<>]|\.\.\.|\bDIR\b(?!/)|\bN\b|\bK\b")


def code_lines(page: Path):
    text = page.read_text()
    for block in FENCE.findall(text):
        joined = block.replace("\\\n", " ")  # a command continued with \
        for line in joined.splitlines():
            line = line.strip().removeprefix("$ ")
            for prefix in (".venv/bin/", "$(BIN)/"):
                line = line.removeprefix(prefix)
            if line.startswith("scilc "):
                yield line


def _subcommand(parser, name):
    (subparsers,) = [
        action for action in parser._actions if hasattr(action, "choices")
        and isinstance(action.choices, dict)
    ]  # fmt: skip
    return subparsers.choices[name]


def commands():
    found = []
    for page in PAGES:
        for line in code_lines(page):
            found.append(
                pytest.param(line, id=f"{page.relative_to(ROOT)}: {line[:60]}")
            )
    return found


@pytest.mark.parametrize("line", commands())
def test_every_command_the_docs_show_parses(line):
    line = re.sub(r'"?\$\w+"?', "1", line)  # a shell variable ("$T"): a value
    try:
        argv = shlex.split(line, comments=True)[1:]
    except ValueError:  # an unbalanced quote: a table's text, not a command
        pytest.skip("not a command line")
    if any(SYNOPSIS.search(token) for token in argv):
        # a synopsis: every option it names is one of its command's
        parser, words = cli_parser.build_parser(), argv
        if argv[:1] == ["learn"]:
            parser, words = learn.build_parser(), argv[1:]
        name = words[0].split("|")[0]
        options = set(_subcommand(parser, name)._option_string_actions)
        named = set(re.findall(r"--[a-z][a-z0-9-]*", " ".join(words)))
        assert named <= options, f"{line!r}: {sorted(named - options)}"
        return
    try:
        if argv[:1] == ["learn"]:
            learn.build_parser().parse_args(argv[1:])
        else:
            cli_parser.build_parser().parse_args(argv)
    except SystemExit as exit_:  # --help, --version
        assert exit_.code == 0
    except UsageError as error:
        raise AssertionError(f"{line!r}: {error}") from None


def test_the_docs_show_commands():
    assert len(commands()) >= 25


@pytest.mark.parametrize("page", PAGES, ids=lambda page: str(page.relative_to(ROOT)))
def test_every_figure_and_example_the_docs_show_exists(page):
    text = page.read_text()
    for target in re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", text):
        assert (page.parent / target).is_file(), f"{page.name}: {target}"
    for link in re.findall(r"(?<!!)\[[^\]]*\]\(([^)\s#]+\.md)(?:#[^)]*)?\)", text):
        assert (page.parent / link).is_file(), f"{page.name}: {link}"
    for included in re.findall(r"^```\{include\}\s+(\S+)", text, re.M):
        assert (page.parent / included).is_file(), f"{page.name}: {included}"
    for script in re.findall(r"\bexamples/(\w+\.py)", text):
        assert (ROOT / "examples" / script).is_file(), f"{page.name}: {script}"


def test_the_readme_is_a_front_door():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) < 150
    assert "make demo" in readme and "make test" in readme and "make docs" in readme
    for page in ("getting-started", "paper", "usage", "human", "learning"):
        assert f"docs/{page}.md" in readme


def _docs_results():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "docs_results", ROOT / "scripts" / "docs_results.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_shipped_study_has_a_generated_page_with_its_figures():
    docs_results = _docs_results()
    names = docs_results.shipped()
    assert {"reproduce", "robustness", "pace_basis"} <= set(names)
    for name in names:
        own = name in docs_results.OWN_COMMANDS
        page = ROOT / "docs" / "results" / (f"{name}.md" if own else f"study-{name}.md")
        assert page.is_file(), f"{page}: run scripts/docs_results.py {name}"
        report = ROOT / "docs" / "data" / "studies" / name / "report.md"
        assert f"../data/studies/{name}/report.md" in page.read_text()
        for figure in re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", report.read_text()):
            assert (report.parent / figure).is_file(), (name, figure)


def test_publishing_copies_the_commands_own_report_figures_and_runs(
    tmp_path, monkeypatch
):
    docs_results = _docs_results()
    sweep = tmp_path / "results" / "sweeps" / "pace_basis"
    sweep.mkdir(parents=True)
    (sweep / "report.md").write_text("# Sweep\n\n| a |\n|---|\n| 1 |\n\n![c](c.png)\n")
    (sweep / "c.png").write_bytes(b"png")
    (sweep / "runs.csv").write_text("a\n1\n")
    (sweep / "unshown.png").write_bytes(b"not shown")
    monkeypatch.setattr(docs_results, "SWEEPS", tmp_path / "results" / "sweeps")
    monkeypatch.setattr(docs_results, "DATA", tmp_path / "data")
    monkeypatch.setattr(docs_results, "PAGES", tmp_path / "pages")
    (tmp_path / "pages").mkdir()
    page = docs_results.publish("pace_basis")
    assert page == tmp_path / "pages" / "study-pace_basis.md"
    target = tmp_path / "data" / "pace_basis"
    assert (target / "report.md").read_text() == (sweep / "report.md").read_text()
    assert (target / "c.png").read_bytes() == b"png"
    assert (target / "runs.csv").read_text() == "a\n1\n"
    assert not (target / "unshown.png").exists()  # only what the report shows
    assert "../data/studies/pace_basis/report.md" in page.read_text()
    # a study with a command of its own has a page of its own name
    assert docs_results.source_of("robustness")[1] == "robustness.md"
    # a source that is not whole is refused before anything published is touched
    (sweep / "c.png").unlink()
    with pytest.raises(docs_results.MissingOutputError, match="c.png is missing"):
        docs_results.publish("pace_basis")
    assert sorted(p.name for p in target.iterdir()) == [
        "c.png",
        "report.md",
        "runs.csv",
    ]
    assert not (tmp_path / "data" / ".pace_basis.building").exists()
    (sweep / "report.md").write_text("![c](../../outside.png)\n")
    with pytest.raises(docs_results.MissingOutputError, match="outside it"):
        docs_results.publish("pace_basis")


def test_publishing_a_single_run_that_was_not_run_is_one_line(
    tmp_path, monkeypatch, capsys
):
    docs_results = _docs_results()
    words = ["sim2", "--out", str(tmp_path / "never_run")]
    monkeypatch.setattr(docs_results, "SINGLE_RUNS", {"panda_realistic": words})
    monkeypatch.setattr(docs_results, "RUNS_DATA", tmp_path / "runs")
    monkeypatch.setattr("sys.argv", ["docs_results.py", "panda_realistic"])
    assert docs_results.main() == 2
    assert "summary.json is missing" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_the_readme_cites_the_paper_instead_of_a_path_a_clone_lacks():
    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    assert "../shared" not in readme
    assert (
        "Iterative\nlearning control based on stretch and compression mapping" in readme
    )
