"""The documentation (README.md and docs/) against the code: every command
it shows is one the parser accepts, every figure it shows exists, every
example script it cites exists (tests/test_examples.py runs each one), and
the README stays a front door."""

import re
import shlex
from pathlib import Path

import pytest

from scilc_drake.app import cli, learn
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
        parser, words = cli.build_parser(), argv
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
            cli.build_parser().parse_args(argv)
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
    for script in re.findall(r"\bexamples/(\w+\.py)", text):
        assert (ROOT / "examples" / script).is_file(), f"{page.name}: {script}"


def test_the_readme_is_a_front_door():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) < 150
    assert "make demo" in readme and "make test" in readme and "make docs" in readme
    for page in ("getting-started", "paper", "usage", "human", "learning"):
        assert f"docs/{page}.md" in readme
