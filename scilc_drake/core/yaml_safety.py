"""YAML a user gave, read with bounds: no duplicate keys, no alias bombs (no Drake)::

    data = load_yaml(text, label="sweep.yaml")     # the Python objects
    check_yaml(text, label="scenario.yaml")         # the same checks only (for
                                                    # text then given to Drake)

Both raise :class:`~scilc_drake.core.errors.InputError` with one short line naming
``label``:

- the text is longer than ``max_chars`` (checked before parsing);
- a mapping gives a key twice (YAML says keys are unique; PyYAML and yaml-cpp
  keep the last one silently), naming the key and both lines;
- the document, with every alias expanded, has more than ``max_nodes`` nodes
  (a 2 KB file of nested aliases expands to billions: counted on the composed
  node graph, where an alias is one shared node, before anything is built);
- an alias refers to its own anchor's node (a recursive document), the
  nesting is deeper than ``max_depth``, or the text holds more than one
  document;
- the text does not parse (PyYAML's message, cut to a few hundred characters).

No message holds a repr of the whole data: every piece of the input quoted is
cut to :data:`QUOTE_CHARS` characters.
"""

from typing import Any

import yaml

from scilc_drake.core.errors import InputError

MAX_CHARS = 1_000_000  # a configuration file is a few kB
MAX_NODES = 1_000_000  # with every alias expanded
MAX_DEPTH = 100  # nested collections
QUOTE_CHARS = 200  # of the input, in a message
MERGE_TAG = "tag:yaml.org,2002:merge"


def shorten(text: object, limit: int = QUOTE_CHARS) -> str:
    """``text`` on one line, cut to ``limit`` characters (an ellipsis marks the cut)."""
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _line(node: yaml.Node) -> int:
    return node.start_mark.line + 1 if node.start_mark is not None else 0


class UniqueKeySafeLoader(yaml.SafeLoader):
    """PyYAML's SafeLoader refusing a mapping that gives a key twice.

    Keys merged in with ``<<`` may be overridden (that is what merging is for);
    a mapping's own keys must be unique.
    """

    label = "YAML"

    def check_unique_keys(self, node: yaml.MappingNode) -> None:
        seen: dict[Any, yaml.Node] = {}
        for key_node, _ in node.value:
            if key_node.tag == MERGE_TAG:
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.setdefault(key, key_node)
            except TypeError:  # an unhashable key: SafeConstructor refuses it
                continue
            if first is not key_node:
                raise InputError(
                    f"{self.label}: duplicate key {shorten(repr(key))} at line "
                    f"{_line(key_node)} (first given at line {_line(first)})"
                )

    def construct_mapping(
        self, node: yaml.MappingNode, deep: bool = False
    ) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            self.check_unique_keys(node)
        return super().construct_mapping(node, deep=deep)


def _check_graph(root: yaml.Node, loader: UniqueKeySafeLoader, label: str, max_nodes: int,
                 max_depth: int) -> None:  # fmt: skip
    """Count ``root``'s nodes and levels with aliases expanded (memoised per
    shared node: linear in the composed graph, where an alias is one node),
    refuse a recursive alias, and check every mapping's keys (no value is built)."""
    done: dict[int, tuple[int, int]] = {}  # id(node) -> (expanded nodes, levels)
    visiting: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        if children_done:
            visiting.discard(key)
            counts = [done[id(child)] for child in _children(node)]
            total = 1 + sum(count for count, _ in counts)
            levels = 1 + max((depth for _, depth in counts), default=0)
            if total > max_nodes:
                raise InputError(
                    f"{label}: the document expands to more than {max_nodes:,} "
                    f"nodes (its aliases repeat too much: the node at line "
                    f"{_line(node)}); refused"
                )
            if levels > max_depth:
                raise InputError(
                    f"{label}: nested more than {max_depth} levels deep (the node "
                    f"at line {_line(node)}); refused"
                )
            done[key] = (total, levels)
            continue
        if key in done:
            continue
        if key in visiting:
            raise InputError(
                f"{label}: an alias (line {_line(node)}) refers to a node "
                "containing itself (a recursive document); refused"
            )
        if isinstance(node, yaml.MappingNode):
            loader.check_unique_keys(node)
        visiting.add(key)
        stack.append((node, True))
        stack.extend(
            (child, False) for child in _children(node) if id(child) not in done
        )


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    return []


def _compose(
    text: object, label: str, max_chars: int, max_nodes: int, max_depth: int
) -> tuple[UniqueKeySafeLoader, yaml.Node | None]:
    """(the loader, the checked root node or None)."""
    if not isinstance(text, str):
        raise InputError(f"{label}: expected text, got {type(text).__name__}")
    if len(text) > max_chars:
        raise InputError(
            f"{label}: {len(text):,} characters; at most {max_chars:,} are allowed"
        )
    loader = UniqueKeySafeLoader(text)
    loader.label = label
    try:
        root = loader.get_single_node()
        if root is not None:
            _check_graph(root, loader, label, max_nodes, max_depth)
    except InputError:
        loader.dispose()
        raise
    except yaml.YAMLError as error:
        loader.dispose()
        raise InputError(f"{label}: {shorten(error)}") from None
    except RecursionError:
        loader.dispose()
        raise InputError(f"{label}: nested too deeply; refused") from None
    return loader, root


def load_yaml(
    text: str,
    label: str,
    *,
    max_chars: int = MAX_CHARS,
    max_nodes: int = MAX_NODES,
    max_depth: int = MAX_DEPTH,
) -> Any:
    """The Python objects of the YAML ``text`` (SafeLoader's), after the checks.

    Raises:
        InputError: one line naming ``label`` (see the module's docstring).
    """
    loader, root = _compose(text, label, max_chars, max_nodes, max_depth)
    try:
        if root is None:
            return None
        return loader.construct_document(root)
    except InputError:
        raise
    except yaml.YAMLError as error:
        raise InputError(f"{label}: {shorten(error)}") from None
    except RecursionError:
        raise InputError(f"{label}: nested too deeply; refused") from None
    finally:
        loader.dispose()


def check_yaml(
    text: str,
    label: str,
    *,
    max_chars: int = MAX_CHARS,
    max_nodes: int = MAX_NODES,
    max_depth: int = MAX_DEPTH,
) -> None:
    """:func:`load_yaml`'s checks, building nothing but the mappings' keys (for
    text that another loader, such as Drake's ``yaml_load_typed``, reads next).

    Raises:
        InputError: one line naming ``label``.
    """
    loader, _ = _compose(text, label, max_chars, max_nodes, max_depth)
    loader.dispose()


__all__ = [
    "MAX_CHARS",
    "MAX_DEPTH",
    "MAX_NODES",
    "UniqueKeySafeLoader",
    "check_yaml",
    "load_yaml",
    "shorten",
]
