"""Sphinx configuration of the scilc-drake documentation (``make docs``)."""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))
os.environ.setdefault("MPLBACKEND", "Agg")

project = "scilc-drake"
author = "the scilc-drake developers"
copyright = "2026, the scilc-drake developers"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinxarg.ext",
    "scilc_docs",  # docs/scilc_docs.py: the generated pages (scenario fields)
    "scilc_study_tables",  # docs/scilc_study_tables.py: tables from the runs' outputs
    # docs/scilc_benchmarks.py: the benchmarks' tables and numbers, from their JSON
    "scilc_benchmarks",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
exclude_patterns = [
    "_build",
    "data",
    "Thumbs.db",
    ".DS_Store",
]  # data: included by pages
html_theme = "pydata_sphinx_theme"
html_title = "scilc-drake"
html_theme_options = {
    "navigation_depth": 3,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
}
html_static_path = []

# a class re-exported by a module documented too (sim2's Sim2Settings): the
# first target is the one meant
suppress_warnings = ["ref.python"]

autodoc_default_options = {"members": True, "undoc-members": False}
autodoc_typehints = "description"
autodoc_member_order = "bysource"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True  # a dataclass's Attributes: once, not twice

# -n (nitpicky): every cross-reference must resolve; what lives outside this
# project (NumPy, pydrake, the standard library's typing) is not documented
# here, so references to it are not checked
nitpicky = True
nitpick_ignore_regex = [
    (
        r"py:.*",
        r"(np|numpy|pydrake|drake|scipy|dask|pd|pyarrow|typing|collections|os)\..*",
    ),
    (
        r"py:.*",
        r"(Context|Diagram|DiagramBuilder|MultibodyPlant|Frame|LeafSystem"
        r"|BasicVector|AbstractValue|OutputPort|InputPort|Simulator|SimulatorConfig"
        r"|State|DiscreteValues|VectorLogSink|PiecewisePolynomial|LinearSystem"
        r"|DrakeLcm|RigidTransform|Path|StrPath|ndarray|Callable|Iterator|Iterable|Sequence"
        r"|ClassVar|Protocol|Any|optional|callable|array_like|StrEnum)",
    ),
    (r"py:class", r"(float|int|str|bool|dict|list|tuple|object|None)"),
    (r"py:class", r"scilc_drake\..*\._.*"),  # private helpers
    # the core's package-level names (re-exported; documented in their module)
    (r"py:.*", r"scilc_drake\.core\.ilc\.[A-Za-z_]+"),
    (r"py:class", r"(pathlib\.Path|yaml\..*|Meshcat|LCM Type|dataclasses\.Field)"),
    # module constants (registries, limits) carry no docstring of their own
    (r"py:data", r".*"),
    (r"py:meth", r"(validate|PeriodKnowledge\..*)"),
    (r"py:class", r"scilc_drake\.core\.ilc\.laws\.Law"),
    # names a docstring or a type hint gives unqualified (the module's own)
    (
        r"py:.*",
        r"(TimeWarp|Sim2Settings|Checkpoint|ArmKinematics|Law|LAWS"
        r"|LearningGrid|TaskPath|PeriodVaryingILC\..*|grid_derivative"
        r"|iteration_average|desired_from_csv|COMMAND_VERDICTS|warps|m|InputError"
        r"|RunFolderError|set_warp|PERIOD_SCHEDULES|MAX_CSV_BYTES|LearningSamples)",
    ),
]
