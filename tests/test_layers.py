"""The package's imports point one way: core <- systems <- experiments <- hardware <-
studies <- app.

Each layer is a folder of scilc_drake (core/, systems/, experiments/, hardware/,
studies/, app/).

Every import counts, also the ones deferred into functions (a cycle hidden by a
deferred import is still a cycle), and ``from scilc_drake.studies import plots``
counts as an import of the module ``scilc_drake.studies.plots``, not only of the
package: the cycle test sees cycles inside a package as well as between layers.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "scilc_drake"

# The layers, in order: a module's layer is the subpackage it lives in.
LAYERS = ["core", "systems", "experiments", "hardware", "studies", "app"]
ORDER = LAYERS


def module_name(path: Path) -> str:
    return ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)


def imports_of(path: Path, package: Path = PACKAGE) -> set[str]:
    """The scilc_drake modules the file imports: ``from A import B`` is
    ``A.B`` where B is a module of the package (a file or a folder), else A."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
            folder = package.parent.joinpath(*node.module.split("."))
            for alias in node.names:
                if (folder / f"{alias.name}.py").is_file() or (
                    folder / alias.name / "__init__.py"
                ).is_file():
                    found.add(f"{node.module}.{alias.name}")
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {name for name in found if name.startswith(package.name + ".")}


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


def first_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """An import cycle of the graph (its modules, the first one repeated at
    the end), or None. A module importing its own package's __init__ is not
    one."""
    state: dict[str, int] = {}

    def visit(module, trail):
        if state.get(module) == 1:
            return [*trail[trail.index(module) :], module]
        if state.get(module) == 2:
            return None
        state[module] = 1
        for target in sorted(edges.get(module, ())):
            if target != module and not module.startswith(
                target.removesuffix(".__init__") + "."
            ):
                cycle = visit(target, [*trail, module])
                if cycle:
                    return cycle
        state[module] = 2
        return None

    for module in sorted(edges):
        cycle = visit(module, [])
        if cycle:
            return cycle
    return None


def test_there_is_no_import_cycle():
    cycle = first_cycle(graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_a_cycle_inside_a_package_is_seen(tmp_path):
    """Two modules of one subpackage importing each other, one through
    ``from package import module`` and deferred into a function: the graph
    has both edges and the cycle test finds the cycle."""
    package = tmp_path / "scilc_drake"
    (package / "studies").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "studies" / "__init__.py").write_text("")
    (package / "studies" / "spec.py").write_text(
        "def check():\n    from scilc_drake.studies import plots\n"
    )
    (package / "studies" / "plots.py").write_text(
        "from scilc_drake.studies.spec import check\n"
    )
    spec_imports = imports_of(package / "studies" / "spec.py", package)
    assert "scilc_drake.studies.plots" in spec_imports
    edges = {
        "scilc_drake.studies.spec": spec_imports,
        "scilc_drake.studies.plots": imports_of(
            package / "studies" / "plots.py", package
        ),
    }
    assert first_cycle(edges) == [
        "scilc_drake.studies.plots",
        "scilc_drake.studies.spec",
        "scilc_drake.studies.plots",
    ]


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
