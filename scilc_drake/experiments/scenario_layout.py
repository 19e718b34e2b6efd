"""A scenario's layout: dotted field names, the flat names of scilc 0.3, comments.

Until scilc 0.3 a scenario was one flat mapping (``method: stretch``,
``period_std_s: 0.5``, ``impedance_stiffness: [...]``); now it is nested
blocks (``ilc.method``, ``periods.std_s``, ``controller.stiffness``).
:data:`FLAT_NAMES` is the one table between the two. It serves:

- loading: a file in the flat layout is migrated node by node (its tags and
  values untouched) before Drake's typed loader reads it, and the caller warns
  once (:func:`migrate_flat_layout`);
- short names: the command line's options and a study spec's ``set`` and
  ``axes`` may name a field by its flat name (``method``, ``period_std_s``,
  ``force_sensor.noise_std_n``); :func:`field_path` gives its dotted path. A
  study's columns keep the name it was given.

This module imports no scenario class (the scenarios import it).
"""

import dataclasses
import inspect

import yaml

from scilc_drake.experiments.checks import ScenarioError
from scilc_drake.experiments.scenario_blocks import SIMULATOR_COMMENTS

_COMMON = {
    # ilc
    "method": "ilc.method",
    "law": "ilc.law",
    "memory_m": "ilc.memory_m",
    "learning_rates": "ilc.learning_rates",
    "grid_step_s": "ilc.grid_step_s",
    "sample_period_s": "ilc.sample_period_s",
    "derivative_filter_cutoff_hz": "ilc.derivative_filter_cutoff_hz",
    "q_filter_cutoff_hz": "ilc.q_filter_cutoff_hz",
    "phase_harmonics": "ilc.phase_harmonics",
    "pace_basis": "ilc.pace_basis",
    "pace_ridge": "ilc.pace_ridge",
    # periods
    "desired_period_s": "periods.desired_period_s",
    "periods": "periods.schedule",
    "period_mean_s": "periods.mean_s",
    "period_std_s": "periods.std_s",
    "periods_s": "periods.listed_s",
    "variation": "periods.variation",
    "warp_size": "periods.warp_size",
    "warp_harmonics": "periods.warp_harmonics",
    # period_knowledge
    "period_knowledge": "period_knowledge.kind",
    "period_predictor": "period_knowledge.predictor",
    "online_phase": "period_knowledge.online",
    # simulator (Drake's SimulatorConfig)
    "integrator_accuracy": "simulator.accuracy",
    "max_step_s": "simulator.max_step_size",
}
# flat name (scilc 0.3) -> dotted path, per simulation
FLAT_NAMES: dict[str, dict[str, str]] = {
    "sim1": {
        **_COMMON,
        "sin_coefficient": "plant.sin_coefficient",
        "cos_coefficient": "plant.cos_coefficient",
        "input_gain": "plant.input_gain",
        "output_gain": "plant.output_gain",
        "initial_state": "plant.initial_state",
        "desired_output_csv": "task.desired_output_csv",
    },
    "sim2": {
        **_COMMON,
        "human_stiffness": "human.stiffness",
        "human_path": "human.path",
        "impedance_stiffness": "controller.stiffness",
        "impedance_damping": "controller.damping",
        "constraint_rate": "controller.constraint_rate",
        "holding_rate": "controller.holding_rate",
        "constraint_settle_s": "controller.constraint_settle_s",
        "posture_stiffness": "controller.posture_stiffness",
        "posture_damping": "controller.posture_damping",
        "singular_value_min": "controller.singular_value_min",
        "task_space": "task.space",
        "start_point_m": "task.start_point_m",
        "first_reference": "task.first_reference",
        "start_joint_guess": "robot.start_joint_guess",
        "urdf_path": "robot.model",
        "end_effector_frame": "robot.end_effector_frame",
        "force_arrow_m_per_n": "visualization.force_arrow_m_per_n",
        "force_sensor": "disturbances.force_sensor",
    },
}
# flat names that are also blocks of the nested layout: flat only as a scalar
_ALSO_BLOCKS = ("periods", "period_knowledge")


def field_path(simulation: str, name: str) -> str:
    """The dotted path of field ``name``: itself, or its flat name's path
    (``method`` -> ``ilc.method``; ``force_sensor.rate_hz`` ->
    ``disturbances.force_sensor.rate_hz``)."""
    table = FLAT_NAMES.get(simulation, {})
    if name in table:
        return table[name]
    head, dot, rest = name.partition(".")
    if dot and head in table and head not in _ALSO_BLOCKS:
        return f"{table[head]}.{rest}"
    return name


def _is_flat(table: dict, key: str, value: yaml.Node) -> bool:
    if key not in table:
        return False
    return key not in _ALSO_BLOCKS or isinstance(value, yaml.ScalarNode)


def migrate_flat_layout(simulation: str, root: yaml.MappingNode, label: str) -> list:
    """Move ``root``'s flat fields (scilc 0.3) into their blocks, in place.

    Returns the moves as (flat name, dotted path), in file order; empty when
    the file is in the nested layout. ScenarioError when a field is given in
    both layouts (``urdf_path`` and ``robot.model``).
    """
    table = FLAT_NAMES[simulation]
    moves = [
        (key.value, table[key.value], value)
        for key, value in root.value
        if isinstance(key, yaml.ScalarNode) and _is_flat(table, key.value, value)
    ]
    if not moves:
        return []
    moved_keys = {flat for flat, _, _ in moves}
    root.value = [
        (key, value)
        for key, value in root.value
        if not (isinstance(key, yaml.ScalarNode) and key.value in moved_keys
                and _is_flat(table, key.value, value))
    ]  # fmt: skip
    for flat, dotted, value in moves:
        *blocks, leaf = dotted.split(".")
        node = root
        for depth, block in enumerate(blocks):
            node = _child_mapping(node, block, ".".join(blocks[: depth + 1]), label)
        if any(key.value == leaf for key, _ in node.value):
            raise ScenarioError(
                f"{label}: {flat} (the flat layout of scilc 0.3) and {dotted} are "
                f"both given; keep {dotted}"
            )
        node.value.append((_key(leaf), value))
    return [(flat, dotted) for flat, dotted, _ in moves]


def _key(name: str) -> yaml.ScalarNode:
    return yaml.ScalarNode("tag:yaml.org,2002:str", name)


def _child_mapping(node: yaml.MappingNode, name: str, path: str, label: str):
    for key, value in node.value:
        if key.value == name:
            if not isinstance(value, yaml.MappingNode):
                raise ScenarioError(f"{label}: {path} must be a mapping of fields")
            return value
    child = yaml.MappingNode("tag:yaml.org,2002:map", [])
    node.value.append((_key(name), child))
    return child


# ---- comments ------------------------------------------------------------------------
def field_comments(schema) -> dict[str, list[str]]:
    """The comment lines written above each field of a dataclass (and its bases).

    A class made at run time (the ``disturbances`` block) has no source: each
    field's comment is the first line of its type's docstring.
    """
    comments: dict[str, list[str]] = {}
    for cls in reversed(schema.__mro__):
        if not dataclasses.is_dataclass(cls):
            continue
        try:
            lines, _ = inspect.getsourcelines(cls)
        except (OSError, TypeError):
            for f in dataclasses.fields(cls):
                doc = inspect.getdoc(f.type) if isinstance(f.type, type) else None
                if doc:
                    comments[f.name] = [f"# {doc.splitlines()[0]}"]
            continue
        block: list[str] = []
        for line in lines[1:]:
            text = line.strip()
            if text.startswith("#"):
                block.append(text)
                continue
            name = text.split(":", 1)[0].strip()
            if block and name.isidentifier() and ":" in text:
                comments[name] = block
            block = []
    return comments


def _comments_of(value) -> dict[str, list[str]]:
    if dataclasses.is_dataclass(value):
        return field_comments(type(value))
    if hasattr(value, "__fields__"):  # a Drake struct: SimulatorConfig
        return {name: [f"# {text}"] for name, text in SIMULATOR_COMMENTS.items()}
    return {}


def dump_with_comments(scenario, dumped: str) -> str:
    """``dumped`` (the scenario's YAML) with each field's comment above it, at
    every depth (a block's fields under the block)."""
    out: list[str] = []
    path: list[str] = []  # the keys above the current line, one per level
    for line in dumped.splitlines():
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        key = stripped.split(":", 1)[0]
        if indent % 2 or stripped.startswith("- ") or not key.isidentifier():
            out.append(line)
            continue
        level = indent // 2
        del path[level:]
        parent = scenario
        for name in path:
            parent = getattr(parent, name, None)
        comments = _comments_of(parent).get(key, []) if parent is not None else []
        out.extend(" " * indent + comment for comment in comments)
        out.append(line)
        path.append(key)
    return "\n".join(out) + "\n"
