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

A scenario of scilc 0.4 named its variants with strings and sibling blocks
(``ilc.law: norm-optimal`` with a block ``model_law``, ``period_knowledge:
{kind: online, predictor: last, online: {...}}``, ``disturbances.force_sensor:
{enabled: true, ...}``); now each variant is a tagged value carrying only its
own fields (``ilc.law: !NormOptimal {input_change_weight: 0.05}``,
``period_knowledge: !Online {predictor: last, estimator: {...}}``, a
disturbance on when its block is given). :func:`migrate_variants` rewrites
those files node by node, refusing a field the old layout would have ignored
(as scilc 0.4 did), and :data:`MOVED_PATHS` maps the old dotted names, so a
study spec or an option may keep them. The short forms (``law: d-type``,
``period_knowledge: online``) are not old: they load as the named variant.

This module imports no scenario class (the scenarios import it).
"""

import dataclasses

import yaml

from scilc_drake.core.ilc.laws import LAW_VARIANTS, LAWS
from scilc_drake.core.ilc.model_laws import ModelBased
from scilc_drake.core.typed import field_comments  # noqa: F401 (re-exported)
from scilc_drake.core.yaml_safety import shorten
from scilc_drake.experiments.checks import ScenarioError
from scilc_drake.experiments.disturbances import DISTURBANCES
from scilc_drake.experiments.period_knowledge import PERIOD_KNOWLEDGE, OnlinePhaseSpec
from scilc_drake.experiments.periods import PERIOD_SCHEDULES, VARIATIONS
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


# the dotted names of scilc 0.4 whose field moved into a variant: old prefix
# -> new prefix (the longest prefix that matches wins)
MOVED_PATHS = {
    "periods.mean_s": "periods.schedule.mean_s",
    "periods.std_s": "periods.schedule.std_s",
    "periods.warp_size": "periods.variation.size",
    "periods.warp_harmonics": "periods.variation.harmonics",
    "model_law": "ilc.law",
    "period_knowledge.kind": "period_knowledge",
    "period_knowledge.online": "period_knowledge.estimator",
}


def field_path(simulation: str, name: str) -> str:
    """The dotted path of field ``name``: itself, its flat name's path
    (``method`` -> ``ilc.method``; ``force_sensor.rate_hz`` ->
    ``disturbances.force_sensor.rate_hz``), or where a field of scilc 0.4
    moved (``model_law.input_change_weight`` ->
    ``ilc.law.input_change_weight``)."""
    table = FLAT_NAMES.get(simulation, {})
    path = name
    if name in table:
        path = table[name]
    else:
        head, dot, rest = name.partition(".")
        if dot and head in table and head not in _ALSO_BLOCKS:
            path = f"{table[head]}.{rest}"
    for old in sorted(MOVED_PATHS, key=len, reverse=True):
        if path == old or path.startswith(old + "."):
            return MOVED_PATHS[old] + path[len(old) :]
    return path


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


# ---- the variants of scilc 0.4 -> tagged values ---------------------------------------
_MAP_TAG = "tag:yaml.org,2002:map"


def _plain(node: yaml.Node):
    """A node's plain value (None when it holds tags of its own)."""
    try:
        return yaml.safe_load(yaml.serialize(node))
    except yaml.YAMLError:
        return None


def _is_default(node: yaml.Node, default) -> bool:
    value = _plain(node)
    if dataclasses.is_dataclass(default):
        default = dataclasses.asdict(default)
    if isinstance(default, dict):
        return isinstance(value, dict) and all(
            key in default and value[key] == default[key] for key in value
        )
    return value == default


def _entry(node: yaml.MappingNode, key: str):
    for index, (name, value) in enumerate(node.value):
        if isinstance(name, yaml.ScalarNode) and name.value == key:
            return index, value
    return None, None


def _pop(node: yaml.MappingNode, key: str):
    index, value = _entry(node, key)
    if index is not None:
        del node.value[index]
    return value


def _tagged(variant: type, fields: list | None = None) -> yaml.MappingNode:
    return yaml.MappingNode(f"!{variant.__name__}", fields or [], flow_style=True)


def _variant_of_name(registry, block: str, node: yaml.ScalarNode, label: str):
    if node.value not in registry.variants:
        raise ScenarioError(
            f"{label}: unknown {block} {shorten(repr(node.value))}; choose one of "
            f"{', '.join(registry.variants)}"
        )
    return registry.variants[node.value]


def _variant_of_tag(registry, node: yaml.Node):
    for variant in registry.variants.values():
        if node.tag == f"!{variant.__name__}":
            return variant
    return None


def _own_fields(variant: type) -> dict:
    """The variant's fields and their defaults."""
    defaults = variant()
    return {f.name: getattr(defaults, f.name) for f in dataclasses.fields(variant)}


def _move_fields(
    fields: list,
    variant: type,
    target: yaml.MappingNode,
    old: str,
    why: str,
    label: str,
) -> None:
    """Move the old block's (key, value) ``fields`` into the variant's mapping
    ``target``; a field the variant lacks must hold its old default."""
    own = _own_fields(variant)
    for key, value in fields:
        name = key.value
        if name in own:
            if _entry(target, name)[0] is not None:
                raise ScenarioError(
                    f"{label}: {old}.{name} (the layout of scilc 0.4) and the "
                    f"variant's {name} are both given; keep the variant's"
                )
            target.value.append((key, value))
        elif not _is_default(value, _OLD_DEFAULTS.get(f"{old}.{name}", object())):
            raise ScenarioError(
                f"{label}: {old}.{name} would be ignored: {why}; remove it or "
                "change that setting"
            )


# the defaults of scilc 0.4's fields that moved into variants
_OLD_DEFAULTS = {
    **{
        f"model_law.{k}": v
        for k, v in _own_fields(LAWS["norm-optimal"].variant).items()
    },
    **{f"model_law.{k}": v for k, v in _own_fields(LAWS["gradient"].variant).items()},
    **{f"model_law.{k}": v for k, v in _own_fields(LAWS["inverse"].variant).items()},
    "period_knowledge.predictor": "last",
    "period_knowledge.online": OnlinePhaseSpec(),
}


def _migrate_law(root: yaml.MappingNode, label: str, moves: list) -> None:
    _, ilc = _entry(root, "ilc")
    law_node = None
    if isinstance(ilc, yaml.MappingNode):
        index, law_node = _entry(ilc, "law")
        if isinstance(law_node, yaml.ScalarNode) and law_node.tag != _MAP_TAG:
            if law_node.tag.startswith("!"):  # a tag on a scalar: Drake says so
                law_node = None
            else:
                variant = _variant_of_name(LAW_VARIANTS, "ilc.law", law_node, label)
                law_node = _tagged(variant)
                ilc.value[index] = (ilc.value[index][0], law_node)
        elif isinstance(law_node, yaml.MappingNode) and law_node.tag == _MAP_TAG:
            raise ScenarioError(
                f"{label}: ilc.law needs a tag ({LAW_VARIANTS.tags()}) or a law's "
                f"name ({', '.join(LAW_VARIANTS.variants)})"
            )
    old = _pop(root, "model_law")
    if old is None:
        return
    if not isinstance(old, yaml.MappingNode):
        raise ScenarioError(f"{label}: model_law must be a mapping of fields")
    moves.append(("model_law", "ilc.law"))
    variant = _variant_of_tag(LAW_VARIANTS, law_node) if law_node is not None else None
    if variant is None or not issubclass(variant, ModelBased):
        shown = variant.name if variant else "the scenario's default law"
        why = f"ilc.law is {shown!r}, not a model-based law"
        _move_fields(old.value, _NoFields, _tagged(_NoFields), "model_law", why, label)
        return
    why = f"ilc.law is {variant.name!r}, which has no such setting"
    _move_fields(old.value, variant, law_node, "model_law", why, label)


@dataclasses.dataclass
class _NoFields:
    """A variant without fields (the migration's stand-in for a law's)."""


def _migrate_knowledge(root: yaml.MappingNode, label: str, moves: list) -> None:
    index, node = _entry(root, "period_knowledge")
    if node is None:
        return
    if isinstance(node, yaml.ScalarNode) and not node.tag.startswith("!"):
        variant = _variant_of_name(PERIOD_KNOWLEDGE, "period_knowledge", node, label)
        root.value[index] = (root.value[index][0], _tagged(variant))
        return
    if not isinstance(node, yaml.MappingNode) or node.tag != _MAP_TAG:
        return  # tagged (or not a mapping: Drake says what is wrong)
    keys = {key.value for key, _ in node.value}
    if not keys <= {"kind", "predictor", "online"}:
        raise ScenarioError(
            f"{label}: period_knowledge needs a tag ({PERIOD_KNOWLEDGE.tags()}) or "
            f"a kind's name ({', '.join(PERIOD_KNOWLEDGE.variants)})"
        )
    # scilc 0.4: {kind, predictor, online}
    kind = _pop(node, "kind")
    if kind is None:
        variant = PERIOD_KNOWLEDGE.variants["oracle"]
    elif not isinstance(kind, yaml.ScalarNode):
        raise ScenarioError(f"{label}: period_knowledge.kind must be a kind's name")
    else:
        variant = _variant_of_name(PERIOD_KNOWLEDGE, "period_knowledge", kind, label)
    if keys - {"kind"}:
        moves.append(("period_knowledge.kind", "period_knowledge"))
    fields = []
    for key, value in node.value:
        if key.value == "online":
            key = yaml.ScalarNode("tag:yaml.org,2002:str", "estimator")
            old_name = "online"
        else:
            old_name = key.value
        fields.append((key, value, old_name))
    target = _tagged(variant)
    own = _own_fields(variant)
    for key, value, old_name in fields:
        if key.value in own:
            target.value.append((key, value))
        elif not _is_default(value, _OLD_DEFAULTS[f"period_knowledge.{old_name}"]):
            raise ScenarioError(
                f"{label}: period_knowledge.{old_name} would be ignored: "
                f"period_knowledge is {variant.name!r} (!{variant.__name__}); "
                "remove it or change that setting"
            )
    root.value[index] = (root.value[index][0], target)


def _migrate_disturbances(root: yaml.MappingNode, label: str, moves: list) -> None:
    _, node = _entry(root, "disturbances")
    if not isinstance(node, yaml.MappingNode):
        return
    for position, (key, block) in enumerate(list(node.value)):
        if not isinstance(block, yaml.MappingNode) or key.value not in DISTURBANCES:
            continue
        enabled = _pop(block, "enabled")
        if enabled is None:
            continue
        moves.append((f"disturbances.{key.value}.enabled", f"disturbances.{key.value}"))
        on = _plain(enabled)
        if on is True:
            continue
        if on is not False:
            raise ScenarioError(
                f"{label}: disturbances.{key.value}.enabled must be true or false"
            )
        defaults = DISTURBANCES[key.value]()
        for name, value in block.value:
            if not _is_default(value, getattr(defaults, name.value, object())):
                raise ScenarioError(
                    f"{label}: disturbances.{key.value}.{name.value} would be "
                    f"ignored: disturbances.{key.value}.enabled is false; remove "
                    "it or change that setting"
                )
        node.value[position] = (key, yaml.ScalarNode("tag:yaml.org,2002:null", "null"))


# the periods block of scilc 0.4: its fields that moved into the two variants
_OLD_PERIODS = {
    "mean_s": ("schedule", "gaussian", "mean_s", 10.0),
    "std_s": ("schedule", "gaussian", "std_s", 0.5),
    "warp_size": ("variation", "warp", "size", 0.0),
    "warp_harmonics": ("variation", "warp", "harmonics", 3),
}


def _short_form(node: yaml.MappingNode, key: str, registry, block: str, label: str):
    """The variant field ``key`` of ``node``: a name as its tagged variant (in
    place); an untagged mapping refused. Returns (the variant class or None
    when the key is absent, whether it was tagged in the file)."""
    index, value = _entry(node, key)
    if value is None:
        return None, False
    if isinstance(value, yaml.ScalarNode) and not value.tag.startswith("!"):
        variant = _variant_of_name(registry, block, value, label)
        node.value[index] = (node.value[index][0], _tagged(variant))
        return variant, False
    if isinstance(value, yaml.MappingNode) and value.tag == _MAP_TAG:
        raise ScenarioError(
            f"{label}: {block} needs a tag ({registry.tags()}) or a name "
            f"({', '.join(registry.variants)})"
        )
    return _variant_of_tag(registry, value), True


def _migrate_periods(root: yaml.MappingNode, label: str, moves: list, defaults) -> None:
    _, node = _entry(root, "periods")
    if not isinstance(node, yaml.MappingNode):
        return
    registries = {"schedule": PERIOD_SCHEDULES, "variation": VARIATIONS}
    chosen = {}
    for key, registry in registries.items():
        variant, tagged = _short_form(node, key, registry, f"periods.{key}", label)
        chosen[key] = (variant, tagged)
    listed = _pop(node, "listed_s")
    old = {name: _pop(node, name) for name in _OLD_PERIODS}
    old = {name: value for name, value in old.items() if value is not None}
    if listed is not None and _plain(listed) not in ([], None):
        moves.append(("periods.listed_s", "periods.schedule"))
        variant, tagged = chosen["schedule"]
        default = type(defaults.periods.schedule)
        if variant is not None and (tagged or variant is not default):
            raise ScenarioError(
                f"{label}: periods.schedule would be ignored: the scenario lists its "
                "periods (periods.listed_s); remove it or change that setting"
            )
        listed_variant = PERIOD_SCHEDULES.variants["listed"]
        entry = (_key("periods_s"), listed)
        _set_variant(node, "schedule", _tagged(listed_variant, [entry]))
        chosen["schedule"] = (listed_variant, False)
    for name, value in old.items():
        key, owner, field_name, default = _OLD_PERIODS[name]
        moves.append((f"periods.{name}", f"periods.{key}.{field_name}"))
        variant, tagged = chosen[key]
        if variant is None:
            variant = type(getattr(defaults.periods, key))
        if tagged:
            raise ScenarioError(
                f"{label}: periods.{name} (the layout of scilc 0.4) and periods.{key} "
                f"!{variant.__name__} are both given; give {field_name} in the variant"
            )
        if variant.name != owner:
            if _is_default(value, default):
                continue
            shown = "listed" if variant.name == "listed" else repr(variant.name)
            why = (
                f"the {shown} periods are not drawn at random"
                if key == "schedule"
                else f"periods.variation is {variant.name!r}, not 'warp'"
            )
            raise ScenarioError(
                f"{label}: periods.{name} would be ignored: {why}; remove it or "
                "change that setting"
            )
        index, target = _entry(node, key)
        if target is None:
            target = _tagged(variant)
            node.value.append((_key(key), target))
        target.value.append((_key(field_name), value))


def _set_variant(node: yaml.MappingNode, key: str, value: yaml.Node) -> None:
    index, _ = _entry(node, key)
    if index is None:
        node.value.append((_key(key), value))
    else:
        node.value[index] = (node.value[index][0], value)


def migrate_variants(
    simulation: str, root: yaml.MappingNode, label: str, defaults=None
) -> list:
    """Rewrite ``root``'s variants of scilc 0.4 and short forms as tagged values,
    in place. Returns the moves of the 0.4 layout, as (old name, new name)
    (empty when the file is in the current layout: short forms are not
    moves). ScenarioError naming the field when an old field would have been
    ignored, or a variant's mapping has no tag."""
    moves: list = []
    if defaults is not None:
        _migrate_periods(root, label, moves, defaults)
    _migrate_law(root, label, moves)
    _migrate_knowledge(root, label, moves)
    if simulation == "sim2":
        _migrate_disturbances(root, label, moves)
    return moves


def scalar_knowledge_to_block(root: yaml.MappingNode) -> None:
    """``period_knowledge: NAME`` (the short form, also a flat name of 0.3) as
    the block ``{kind: NAME}``, so that the flat migration can add the flat
    layout's predictor to it without a warning for the short form itself."""
    index, node = _entry(root, "period_knowledge")
    if isinstance(node, yaml.ScalarNode) and not node.tag.startswith("!"):
        root.value[index] = (
            root.value[index][0],
            yaml.MappingNode(_MAP_TAG, [(_key("kind"), node)]),
        )
