"""YAML read with bounds (core.yaml_safety): duplicate keys, alias bombs,
recursive aliases, deep nesting and long text are refused in one short line;
plain YAML loads as yaml.safe_load does.
"""

import pytest

from scilc_drake.core import yaml_safety
from scilc_drake.core.errors import InputError
from scilc_drake.core.yaml_safety import MAX_NODES, check_yaml, load_yaml
from tests.helpers import alias_bomb


# ---- yaml_safety -------------------------------------------------------------
@pytest.mark.parametrize("check", [load_yaml, check_yaml])
def test_an_alias_bomb_is_refused_at_once_in_one_short_line(check, monkeypatch):
    text = alias_bomb()  # 9**9 = 387 million nodes expanded, from 0.4 kB
    assert len(text) < 2048
    # The count walks the composed graph, where an alias is one shared node
    # (about 30 here), listing each node's children a bounded number of times;
    # expanding the aliases would list them hundreds of millions of times.
    listed = [0]  # a count (a yaml node's repr expands its aliases too)
    children = yaml_safety._children

    def counted_children(node):
        listed[0] += 1
        if listed[0] > 1000:
            raise AssertionError("the check expands the aliases")
        return children(node)

    monkeypatch.setattr(yaml_safety, "_children", counted_children)
    with pytest.raises(InputError) as caught:
        check(text, "bomb.yaml")
    message = str(caught.value)
    assert message.startswith("bomb.yaml: the document expands to more than ")
    assert f"{MAX_NODES:,} nodes" in message
    assert "\n" not in message and len(message) < 300


def test_a_document_below_the_node_cap_loads_with_its_aliases_expanded():
    data = load_yaml(alias_bomb(levels=3, width=4), "small.yaml")
    assert data["a2"] == [[["x"] * 4] * 4] * 4
    with pytest.raises(InputError, match="more than 20 nodes"):
        load_yaml(alias_bomb(levels=3, width=4), "small.yaml", max_nodes=20)


@pytest.mark.parametrize("check", [load_yaml, check_yaml])
def test_a_duplicate_key_is_refused_naming_it_and_its_lines(check):
    text = "method: stretch\nseed: 1\nmethod: zero-fill\n"
    with pytest.raises(InputError) as caught:
        check(text, "dup.yaml")
    assert str(caught.value) == (
        "dup.yaml: duplicate key 'method' at line 3 (first given at line 1)"
    )


def test_a_nested_duplicate_key_is_refused_and_merged_keys_may_be_overridden():
    with pytest.raises(InputError, match=r"duplicate key 'x' at line 3"):
        load_yaml("outer:\n  x: 1\n  x: 2\n", "n.yaml")
    merged = load_yaml("base: &b {x: 1, y: 2}\nd: {<<: *b, x: 3}\n", "m.yaml")
    assert merged["d"] == {"x": 3, "y": 2}


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("a: &x [*x]\n", "recursive document"),
        ("[" * 150 + "]" * 150, "nested more than 100 levels deep"),
        ("[" * 5000, "nested too deeply"),
        ("a: 1\n---\nb: 2\n", "expected a single document"),
    ],
)
def test_recursive_deep_and_multi_document_yaml_is_refused(text, fragment):
    with pytest.raises(InputError, match=fragment):
        load_yaml(text, "x.yaml")


def test_long_text_is_refused_before_parsing_and_quotes_are_cut(monkeypatch):
    def parser(*args, **kwargs):
        raise AssertionError("the long text was handed to the parser")

    with monkeypatch.context() as patch, pytest.raises(InputError) as caught:
        patch.setattr(yaml_safety, "UniqueKeySafeLoader", parser)
        check_yaml("x" * 1_000_001, "long.yaml")
    assert str(caught.value) == (
        "long.yaml: 1,000,001 characters; at most 1,000,000 are allowed"
    )
    with pytest.raises(InputError) as caught:  # a parse error quoting a long line
        load_yaml("key: [" + "y" * 5000 + "\n", "cut.yaml")
    assert len(str(caught.value)) <= len("cut.yaml: ") + 200
    with pytest.raises(InputError) as caught:  # a duplicate long key
        load_yaml(f"{'k' * 5000}: 1\n{'k' * 5000}: 2\n", "key.yaml")
    assert len(str(caught.value)) < 300


def test_plain_yaml_loads_as_safe_load_does():
    text = "a: 1\nb: [1.5, two, null]\nc: {d: true}\n"
    assert load_yaml(text, "ok.yaml") == {
        "a": 1,
        "b": [1.5, "two", None],
        "c": {"d": True},
    }
    assert load_yaml("", "empty.yaml") is None
    assert check_yaml(text, "ok.yaml") is None
    with pytest.raises(InputError, match="python/object"):
        load_yaml("!!python/object:os.system {}\n", "unsafe.yaml")
