"""Dataclasses that Drake's typed YAML reads: resolved field types, tagged variants.

``pydrake.common.yaml.yaml_load_typed`` reads a dataclass's ``Field.type``
as it is; under ``from __future__ import annotations`` that is a string.
:func:`typed_fields` resolves them once, when the class is defined.
"""

import dataclasses
import inspect
import types
import typing
from typing import Any

import yaml

from scilc_drake.core.errors import ConfigError


def field_comments(schema: type) -> dict[str, list[str]]:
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
                kinds = [a for a in typing.get_args(f.type) if a is not type(None)]
                kind = kinds[0] if len(kinds) == 1 else f.type  # Optional[X]: X
                doc = inspect.getdoc(kind) if isinstance(kind, type) else None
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


def typed_fields(cls: type) -> type:
    """Class decorator (after ``@dataclass``): every field's type resolved from
    its annotation, so Drake's YAML loader and dumper can read it."""
    hints = typing.get_type_hints(cls)
    for item in dataclasses.fields(cls):
        item.type = hints[item.name]
    return cls


class VariantRegistry:
    """The variants a tagged scenario field may hold, by name, and the fields
    typed by their union (Drake's YAML picks a variant by its tag,
    ``!ClassName {...}``).

    The union's first member is ``untagged``, a class that only says a tag is
    missing: an untagged mapping loads as it, and :meth:`variant` refuses it,
    so a mapping without a tag is never silently some default variant.

    Args:
        what: the field's kind in messages ("law", "period knowledge").
        untagged: the placeholder class (a dataclass without fields).
    """

    def __init__(self, what: str, untagged: type):
        self.what = what
        self.untagged = untagged
        self.variants: dict[str, type] = {}
        self._fields: list[dataclasses.Field[Any]] = []

    def register(self, variant: type) -> type:
        """Add ``variant`` (a dataclass with a ClassVar ``name``) under its
        name; usable as a class decorator. The typed fields follow."""
        name: str = variant.name  # type: ignore[attr-defined] # a ClassVar of the variant
        known = self.variants.get(name)
        if known is not None and known is not variant:
            raise ValueError(f"{self.what} {name!r} is registered already")
        for other in self.variants.values():
            if other.__name__ == variant.__name__ and other is not variant:
                raise ValueError(f"a {self.what} variant {variant.__name__} exists")
        self.variants[name] = variant
        for owner in self._fields:
            owner.type = self.union()
        return variant

    def unregister(self, name: str) -> None:
        """Remove the variant called ``name`` (a test's, an experiment's)."""
        self.variants.pop(name, None)
        for owner in self._fields:
            owner.type = self.union()

    def union(self) -> Any:
        """The union of the variants, the placeholder first."""
        return typing.Union[(self.untagged, *self.variants.values())]  # noqa: UP007 (Drake's YAML reads typing.Union)

    def type_field(self, owner: dataclasses.Field[Any]) -> None:
        """Type the dataclass field ``owner`` by the union, now and after
        every :meth:`register`."""
        owner.type = self.union()
        if owner not in self._fields:
            self._fields.append(owner)

    def tags(self) -> str:
        return ", ".join(f"!{variant.__name__}" for variant in self.variants.values())

    def variant(self, choice: Any, block: str) -> Any:
        """The variant ``choice`` names: a name (its defaults) or a variant
        (returned as it is); ``InputError`` naming ``block`` otherwise."""
        if isinstance(choice, str):
            if choice not in self.variants:
                raise ConfigError(
                    f"unknown {block} {choice!r}; choose one of "
                    f"{', '.join(self.variants)}"
                )
            return self.variants[choice]()
        if isinstance(choice, self.untagged):
            raise ConfigError(
                f"{block} needs a tag ({self.tags()}) or a {self.what}'s name "
                f"({', '.join(self.variants)})"
            )
        if not isinstance(choice, tuple(self.variants.values())):
            raise ConfigError(
                f"{block} must be a {self.what}'s name or variant "
                f"({', '.join(self.variants)}), got {type(choice).__name__}"
            )
        return choice


# ---- plain data <-> dataclasses, without Drake ------------------------------------
# (scilc learn reads its folders' settings on a robot PC that has no Drake; the
# scenarios use Drake's yaml_load_typed on the same classes)
TAG_KEY = "_tag"


class TaggedLoader(yaml.SafeLoader):
    """PyYAML's safe loader that keeps a mapping's tag (``!NormOptimal {...}``)
    as its ``_tag`` entry, as Drake's loader does; a tag on anything else is
    refused."""


def _construct_tagged(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> Any:
    if not isinstance(node, yaml.MappingNode):
        raise yaml.constructor.ConstructorError(
            None, None, f"the tag !{suffix} must be on a mapping", node.start_mark
        )
    mapping = loader.construct_mapping(node, deep=True)
    return {TAG_KEY: f"!{suffix}", **mapping}


TaggedLoader.add_multi_constructor("!", _construct_tagged)


class TaggedDumper(yaml.SafeDumper):
    """PyYAML's safe dumper that writes a ``_tag`` entry as the mapping's tag."""


def _represent_dict(dumper: yaml.SafeDumper, data: dict[str, Any]) -> yaml.Node:
    if TAG_KEY in data:
        rest = {k: v for k, v in data.items() if k != TAG_KEY}
        return dumper.represent_mapping(data[TAG_KEY], rest, flow_style=not rest)
    return dumper.represent_dict(data)


TaggedDumper.add_representer(dict, _represent_dict)


def to_plain(value: Any, schema: Any = None) -> Any:
    """A dataclass (and what it holds) as plain data; a variant of a union
    field carries its tag (``_tag``), as Drake's dumper writes it."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        hints = typing.get_type_hints(type(value))
        plain = {
            f.name: to_plain(getattr(value, f.name), _field_type(f, hints))
            for f in dataclasses.fields(value)
        }
        field_type = typing.get_origin(schema)
        if field_type in (typing.Union, types.UnionType):
            plain = {TAG_KEY: f"!{type(value).__name__}", **plain}
        return plain
    if isinstance(value, list | tuple):
        return [to_plain(item) for item in value]
    if isinstance(value, dict):
        return {key: to_plain(item) for key, item in value.items()}
    return value


def _field_type(item: dataclasses.Field[Any], hints: dict[str, Any]) -> Any:
    """A field's type: the resolved one (a VariantRegistry's union), else
    its annotation."""
    if isinstance(item.type, str) or item.type is object:
        return hints.get(item.name)
    return item.type


def from_plain(schema: type, data: Any, block: str) -> Any:
    """``schema`` (a dataclass) from plain data (a mapping, a variant's tagged
    as ``_tag``), every field's type checked; ``ConfigError`` naming
    ``block.FIELD`` for an unknown key or a wrong type. A field left out keeps
    its default."""
    if not isinstance(data, dict):
        raise ConfigError(f"{block} must be a mapping of fields, got {_shown(data)}")
    hints = typing.get_type_hints(schema)
    fields = {f.name: f for f in dataclasses.fields(schema)}
    unknown = [key for key in data if key not in fields and key != TAG_KEY]
    if unknown:
        raise ConfigError(
            f"{block} has no field {unknown[0]!r} (its fields: "
            f"{', '.join(fields) or 'none'})"
        )
    values = {}
    for name, item in data.items():
        if name == TAG_KEY:
            continue
        field_type = _field_type(fields[name], hints)
        values[name] = _typed(field_type, item, f"{block}.{name}")
    instance = schema()
    for name, value in values.items():
        setattr(instance, name, value)
    return instance


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _typed(field_type: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(field_type)
    arguments = typing.get_args(field_type)
    if origin in (typing.Union, types.UnionType):
        variants = [a for a in arguments if a is not type(None)]
        if value is None and type(None) in arguments:
            return None
        if len(variants) == 1:  # Optional[X]
            return _typed(variants[0], value, path)
        if isinstance(value, str) and all(hasattr(v, "name") for v in variants[1:]):
            return value  # a variant's name: the owner's __setattr__ resolves it
        if isinstance(value, dict):
            tag = value.get(TAG_KEY)
            for variant in variants:
                if tag == f"!{variant.__name__}":
                    return from_plain(variant, value, path)
            first = variants[0]
            if (
                tag is None
                and isinstance(first, type)
                and dataclasses.is_dataclass(first)
                and dataclasses.fields(first)
            ):
                # Drake's rule: an untagged mapping is the union's first type
                # (a registry's first is a placeholder without fields: refused)
                return from_plain(first, value, path)
            names = ", ".join(f"!{v.__name__}" for v in variants[1:])
            raise ConfigError(f"{path} needs one of the tags {names}, got {tag}")
        raise ConfigError(f"{path} must be a tagged mapping, got {_shown(value)}")
    if isinstance(field_type, type) and dataclasses.is_dataclass(field_type):
        return from_plain(field_type, value, path)
    if origin is list:
        if not isinstance(value, list):
            raise ConfigError(f"{path} must be a list, got {_shown(value)}")
        (item_type,) = arguments or (object,)
        return [_typed(item_type, item, f"{path}[{i}]") for i, item in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{path} must be a mapping, got {_shown(value)}")
        return dict(value)
    if field_type is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path} must be a number, got {_shown(value)}")
        return float(value)
    if field_type is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path} must be an integer, got {_shown(value)}")
        return value
    if field_type is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path} must be true or false, got {_shown(value)}")
        return value
    if field_type is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path} must be text, got {_shown(value)}")
        return value
    return value
