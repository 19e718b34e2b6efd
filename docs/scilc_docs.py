"""The documentation's own Sphinx directives: pages generated from the code.

``scilc-scenario sim1|sim2``: every field of a simulation's scenario with its
meaning and units, from the dataclasses and their comments (what
``scilc show-scenario`` prints, the same function). ``scilc-variants
sim1|sim2``: every variant its tagged fields take (``show-scenario --variants``).
"""

from pathlib import Path

from docutils import nodes
from sphinx.util.docutils import SphinxDirective


class ScenarioFields(SphinxDirective):
    required_arguments = 1  # sim1 | sim2

    def run(self):
        from scilc_drake.experiments.scenario_files import (
            dump_scenario_with_comments,
            scenario_class,
        )

        text = dump_scenario_with_comments(scenario_class(self.arguments[0])())
        block = nodes.literal_block(text, text)
        block["language"] = "yaml"
        return [block]


class ScenarioVariants(SphinxDirective):
    """``scilc-variants sim1|sim2``: every variant of the scenario's tagged
    fields (what ``scilc show-scenario --variants`` prints)."""

    required_arguments = 1

    def run(self):
        from scilc_drake.experiments.scenario_files import variants_reference

        text = variants_reference(self.arguments[0])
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


class LcmLoopTable(SphinxDirective):
    """``scilc-lcm-loop FILE.json``: the table of ``benchmarks/lcm_loop.py``'s
    output (the two processes' figures per trial), as it measured them."""

    required_arguments = 1

    def run(self):
        import json

        from docutils.statemachine import StringList

        path = Path(self.env.relfn2path(self.arguments[0])[1])
        self.env.note_dependency(str(path))
        data = json.loads(path.read_text())
        lines = [
            "| trial | T_i (s) | statuses handled (/s) | real-time rate, controller "
            "/ robot | command period mean / std / largest (ms) | expired "
            "commands | max_force vs sim2 | max_error vs sim2 |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for row in data["trials"]:
            if row["controller_realtime_rate"] is None:  # memq: no timing
                lines.append(
                    f"| {row['iteration']} | {row['period']:.4g} | "
                    f"{row['status_rate_hz']:.0f} | - | - | "
                    f"{100 * row['expired_share']:.3f} % | "
                    f"{100 * row['max_force_vs_sim2']:+.2f} % | "
                    f"{100 * row['max_error_vs_sim2']:+.2f} % |"
                )
                continue
            mean, std, largest = row["command_period_ms"]
            lines.append(
                f"| {row['iteration']} | {row['period']:.4g} | "
                f"{row['status_rate_hz']:.0f} | "
                f"{row['controller_realtime_rate']:.3f} / "
                f"{row['robot_realtime_rate']:.3f} | {mean:.3f} / {std:.3f} / "
                f"{largest:.2f} | {100 * row['expired_share']:.3f} % | "
                f"{100 * row['max_force_vs_sim2']:+.2f} % | "
                f"{100 * row['max_error_vs_sim2']:+.2f} % |"
            )
        node = nodes.container()
        self.state.nested_parse(StringList(lines, source=str(path)), 0, node)
        return node.children


def setup(app):
    app.add_directive("scilc-lcm-loop", LcmLoopTable)
    app.add_directive("scilc-scenario", ScenarioFields)
    app.add_directive("scilc-variants", ScenarioVariants)
    app.add_directive("pydrake_system", SystemPorts)
    app.connect("autodoc-process-docstring", escape_bars)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
