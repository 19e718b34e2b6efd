"""The package's imports point one way: core <- systems <- experiments <- hardware <-
studies <- app.

Each layer is a folder of scilc_drake (core/, systems/, experiments/, hardware/,
studies/, app/).

Every import counts, also the ones deferred into functions (a cycle hidden by a
deferred import is still a cycle).
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "scilc_drake"

# The layers, in order: a module's layer is the subpackage it lives in.
LAYERS = ["core", "systems", "experiments", "hardware", "studies", "app"]
ORDER = LAYERS


def module_name(path: Path) -> str:
    return ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)


def imports_of(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {name for name in found if name.startswith("scilc_drake.")}


def layer_of(module: str) -> str:
    parts = module.split(".")
    if parts[1:] == ["__init__"]:
        return LAYERS[-1]  # the package's own __init__ may re-export anything
    assert parts[1] in LAYERS, f"{module} is in no layer folder ({LAYERS})"
    return parts[1]


def graph() -> dict[str, set[str]]:
    modules = {module_name(p): imports_of(p) for p in PACKAGE.rglob("*.py")}
    known = set(modules)
    return {
        name: {
            target if target in known else f"{target}.__init__"
            for target in targets
            if target in known or f"{target}.__init__" in known
        }
        for name, targets in modules.items()
    }


def test_no_module_imports_a_layer_above_it():
    wrong = []
    for module, targets in graph().items():
        for target in targets:
            if ORDER.index(layer_of(target)) > ORDER.index(layer_of(module)):
                wrong.append(f"{module} -> {target}")
    assert not wrong, wrong


def test_there_is_no_import_cycle():
    edges = graph()
    state: dict[str, int] = {}

    def visit(module, trail):
        if state.get(module) == 1:
            raise AssertionError("import cycle: " + " -> ".join([*trail, module]))
        if state.get(module) == 2:
            return
        state[module] = 1
        for target in sorted(edges.get(module, ())):
            if target != module and not module.startswith(
                target.removesuffix(".__init__") + "."
            ):
                visit(target, [*trail, module])
        state[module] = 2

    for module in sorted(edges):
        visit(module, [])


def test_the_core_imports_no_drake():
    for path in (PACKAGE / "core").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else []
            )
            assert not any(n.startswith("pydrake") for n in names), path
