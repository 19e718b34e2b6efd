"""Scenario files: a scenario read from YAML (a file or a shipped one) and
written back as YAML with each field's comment.

    scenario = load_scenario("sim2", "scenarios/paper_sim2.yaml")
    print(dump_scenario_with_comments(scenario))   # loads back unchanged

Reading checks the text first (:func:`~scilc_drake.core.yaml_safety.check_yaml`),
migrates the layouts of scilc 0.3 and 0.4 (one warning line), then loads it
with ``pydrake.common.yaml.yaml_load_typed``, as Drake's own examples do: an
unknown key, a wrong type or YAML that does not parse is an error. Relative
paths inside a file are made relative to its folder.
:func:`variants_reference` prints every variant the tagged fields may take.
The scenarios themselves are :mod:`scilc_drake.experiments.scenarios`.
"""

import dataclasses
import importlib.resources
import inspect
import logging
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from scilc_drake.core.errors import ConfigError, InputError
from scilc_drake.core.files import describe_path, read_user_file
from scilc_drake.core.ilc import laws_for
from scilc_drake.core.typed import TaggedLoader, from_plain
from scilc_drake.core.yaml_safety import MAX_CHARS, check_yaml, shorten
from scilc_drake.experiments.checks import ScenarioError
from scilc_drake.experiments.disturbances import DISTURBANCES
from scilc_drake.experiments.period_knowledge import PERIOD_KNOWLEDGE
from scilc_drake.experiments.periods import PERIOD_SCHEDULES, VARIATIONS
from scilc_drake.experiments.scenario_layout import (
    dump_with_comments,
    migrate_flat_layout,
    migrate_variants,
    scalar_knowledge_to_block,
)
from scilc_drake.experiments.scenarios import Sim1Settings, Sim2Settings, dump_scenario

LOG = logging.getLogger("scilc_drake")

SIMULATIONS = {"sim1": Sim1Settings, "sim2": Sim2Settings}


def scenario_class(simulation: str):
    try:
        return SIMULATIONS[simulation]
    except KeyError:
        raise ScenarioError(
            f"unknown simulation {simulation!r}; choose one of {', '.join(SIMULATIONS)}"
        ) from None


def shipped_scenarios() -> dict[str, Path]:
    """The scenarios shipped inside the package, by name (``panda_circle``, ...)."""
    folder = Path(str(importlib.resources.files("scilc_drake") / "shipped_scenarios"))
    return {path.stem: path for path in sorted(folder.glob("*.yaml"))}


def find_scenario_file(path: Path | str) -> Path:
    """``path`` if it is a regular file, else the shipped scenario of that name.

    A folder, FIFO or device at ``path`` is named as what it is (not "not found").
    """
    path = Path(path)
    if path.is_file():
        return path
    shipped = shipped_scenarios()
    name = path.name.removesuffix(".yaml")
    if path.parent == Path(".") and name in shipped:
        return shipped[name]
    kind = describe_path(path)
    if kind is not None:
        raise ScenarioError(f"scenario file {path} is {kind}, not a file")
    raise ScenarioError(
        f"scenario file not found: {path} (shipped scenarios: {', '.join(shipped)})"
    )


def load_scenario(simulation: str, path: Path | str | None = None):
    """The scenario of ``simulation`` from a YAML file (defaults when None).

    ``path`` is a file, or the name of a shipped scenario (``panda_circle``).
    Relative paths inside it (robot model, package folders, the desired
    output's CSV) are relative to the file's folder, and made absolute here.
    The file must be a regular file of at most
    :data:`~scilc_drake.core.yaml_safety.MAX_CHARS` bytes.
    """
    schema = scenario_class(simulation)
    if path is None:
        return schema()
    path = find_scenario_file(path)
    try:
        text = read_user_file(path, "scenario file", MAX_CHARS)
    except InputError as error:
        raise ScenarioError(str(error)) from None
    scenario = parse_scenario(simulation, text, label=str(path))
    resolve_paths(scenario, path.resolve().parent)
    return scenario


def resolve_paths(scenario, folder: Path) -> None:
    """Make the scenario's relative file paths absolute, relative to ``folder``."""

    def absolute(text: str) -> str:
        if not text or "://" in text or Path(text).is_absolute():
            return text
        return str(folder / text)

    if isinstance(scenario, Sim1Settings):
        scenario.task.desired_output_csv = absolute(scenario.task.desired_output_csv)
    if isinstance(scenario, Sim2Settings):
        scenario.robot.model = absolute(scenario.robot.model)
        scenario.robot.packages = {
            name: absolute(value) for name, value in scenario.robot.packages.items()
        }


def parse_scenario(simulation: str, text: str, label: str = "scenario"):
    """The scenario of ``simulation`` from YAML ``text``; ScenarioError naming
    ``label`` when it does not load.

    The text passes :func:`~scilc_drake.core.yaml_safety.check_yaml` first (bounded
    size, no duplicate key, no alias bomb: Drake's loader keeps the last of two
    equal keys, and expanded a bomb into gigabytes); quoted errors are cut. A
    file in the flat layout of scilc 0.3 is migrated, with one warning line.
    """
    schema = scenario_class(simulation)
    try:
        check_yaml(text, label)
    except InputError as error:
        raise ScenarioError(str(error)) from None
    # composed only: Drake's tags (!LissajousTrajectory) need no constructor
    root = yaml.compose(text, Loader=yaml.SafeLoader)
    if not isinstance(root, yaml.MappingNode):
        raise ScenarioError(
            f"{label} is not a mapping of scenario fields (an empty file, a "
            "list, a single value); leave out --scenario for the defaults"
        )
    _check_keys(root, label)
    scalar_knowledge_to_block(root)
    moved = migrate_flat_layout(simulation, root, label)
    variants_moved = migrate_variants(simulation, root, label, schema())
    text = yaml.serialize(root)
    if variants_moved and not moved:
        old, new = variants_moved[0]
        LOG.warning(
            f"{label}: the layout of scilc 0.4 ({len(variants_moved)} block"
            f"{'s' if len(variants_moved) > 1 else ''} moved into tagged variants, "
            f"e.g. {old} -> {new}); scilc show-scenario {simulation} --scenario "
            f"{label} prints it in the current layout"
        )
    if moved:
        flat, dotted = moved[0]
        LOG.warning(
            f"{label}: the flat layout of scilc 0.3 ({len(moved)} field"
            f"{'s' if len(moved) > 1 else ''} moved into blocks, e.g. {flat} -> "
            f"{dotted}); scilc show-scenario {simulation} --scenario {label} "
            "prints it in the nested layout"
        )
    try:
        return yaml_load_typed(schema=schema, data=text, defaults=schema())
    except Exception as error:  # PyYAML, Drake's schema checks, type conversions
        field_error = _field_error(schema, text)
        raise ScenarioError(
            f"{label}: "
            + (
                shorten(field_error, FIELD_ERROR_CHARS)
                if field_error
                else shorten(error)
            )
        ) from None


# a field's message names its block, field, expectation and the value given
# (the fields a block has, for an unknown one): longer than a quote of Drake's
FIELD_ERROR_CHARS = 400


def _check_keys(node: yaml.Node, label: str) -> None:
    """Every mapping key in the tree is a field name (text): ScenarioError
    naming the first that is not (``1: 2``, ``[a]: b``) and its line."""
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            if not (isinstance(key, yaml.ScalarNode) and key.tag.endswith(":str")):
                shown = key.value if isinstance(key, yaml.ScalarNode) else key.id
                raise ScenarioError(
                    f"{label}: line {key.start_mark.line + 1}: a key must be a "
                    f"field name, got {shorten(repr(shown))}"
                )
            _check_keys(value, label)
    elif isinstance(node, yaml.SequenceNode):
        for item in node.value:
            _check_keys(item, label)


def _field_error(schema: type, text: str) -> str | None:
    """Why Drake's loader refused ``text``, as "BLOCK.FIELD must be ..., got
    ..." (:func:`~scilc_drake.core.typed.from_plain` on the same data, the
    schema's types checked field by field); None when that finds nothing
    (Drake's own message is then the clearer one)."""
    try:
        data = yaml.load(text, Loader=TaggedLoader)  # noqa: S506 (a safe loader)
        from_plain(schema, data, "scenario")
    except ConfigError as error:
        return str(error).removeprefix("scenario.")
    except Exception:  # noqa: BLE001 - only a better message was sought
        return None
    return None


def dump_scenario_with_comments(scenario) -> str:
    """:func:`~scilc_drake.experiments.scenarios.dump_scenario` with each field's comment (meaning, units) above it.

    Loads back to the same scenario (YAML ignores comments).
    """
    return dump_with_comments(scenario, dump_scenario(scenario))


def variants_reference(simulation: str) -> str:
    """Every variant a ``simulation`` scenario's tagged fields may hold, as
    commented YAML (one entry per variant: its tag, its fields with their
    defaults and comments): ``ilc.law`` (the laws of its learning signal),
    ``period_knowledge`` and, in Simulation II, each disturbance's block."""
    from scilc_drake.core.ilc.laws import LAW_VARIANTS

    schema = scenario_class(simulation)
    laws = [LAW_VARIANTS.variants[n] for n in laws_for(schema.LEARNING_SIGNAL)]
    sections = [
        ("periods.schedule", "schedule", list(PERIOD_SCHEDULES.variants.values()), True),
        ("periods.variation", "variation", list(VARIATIONS.variants.values()), True),
        ("ilc.law", "law", laws, True),
        ("period_knowledge", "period_knowledge", list(PERIOD_KNOWLEDGE.variants.values()), True),
    ]  # fmt: skip
    if simulation == "sim2":
        for name, block in DISTURBANCES.items():
            sections.append((f"disturbances.{name}", name, [block], False))
    out: list[str] = []
    for path, key, variants, tagged in sections:
        out.append(f"# ---- {path}: " + ("one of these; its name alone gives its "
                   "defaults" if tagged else "give the block to turn it on") + " ----")  # fmt: skip
        for variant in variants:
            summary = (inspect.getdoc(variant) or "").split("\n\n")[0]
            name = getattr(variant, "name", key)
            out += [f"# {name}: {line}" for line in summary.splitlines()[:1]]
            out += [f"#   {line}" for line in summary.splitlines()[1:]]
            tag = f" !{variant.__name__}" if tagged else ""
            instance = variant()
            if not dataclasses.fields(instance):
                out.append(f"{key}:{tag} {{}}")
                continue
            body = dump_with_comments(instance, yaml_dump_typed(instance))
            out.append(f"{key}:{tag}")
            out += [f"  {line}" if line else line for line in body.splitlines()]
        out.append("")
    return "\n".join(out)
