"""The documentation's own Sphinx directives: pages generated from the code.

``scilc-scenario sim1|sim2``: every field of a simulation's scenario with its
meaning and units, from the dataclasses and their comments (what
``scilc show-scenario`` prints, the same function).
"""

from docutils import nodes
from sphinx.util.docutils import SphinxDirective


class ScenarioFields(SphinxDirective):
    required_arguments = 1  # sim1 | sim2

    def run(self):
        from scilc_drake.experiments.scenarios import (
            dump_scenario_with_comments,
            scenario_class,
        )

        text = dump_scenario_with_comments(scenario_class(self.arguments[0])())
        block = nodes.literal_block(text, text)
        block["language"] = "yaml"
        return [block]


class SystemPorts(SphinxDirective):
    """pydrake's ``pydrake_system`` directive (its docs build has one): the
    system's name and ports, as a short list."""

    has_content = True

    def run(self):
        import yaml

        spec = yaml.safe_load("\n".join(self.content)) or {}
        text = "{}: inputs {}; outputs {}".format(
            spec.get("name", "system"),
            ", ".join(map(str, spec.get("input_ports", []))) or "none",
            ", ".join(map(str, spec.get("output_ports", []))) or "none",
        )
        return [nodes.paragraph(text, "", nodes.literal(text, text))]


def escape_bars(app, what, name, obj, options, lines):
    """Docstrings write |x| for a norm or an absolute value; reStructuredText
    reads |x| as a substitution. Escaped (no docstring here holds a table)."""
    for index, line in enumerate(lines):
        if "|" in line:
            lines[index] = line.replace("|", "\\|")


def setup(app):
    app.add_directive("scilc-scenario", ScenarioFields)
    app.add_directive("pydrake_system", SystemPorts)
    app.connect("autodoc-process-docstring", escape_bars)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
