"""
The ``simplepol-configurations`` directive: one task's registered ids and the keyword arguments each configuration
passes over the class defaults, rendered from ``simplepol_envs.TASKS``.
"""

from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective


def configuration_rows(task: str) -> list[tuple[str, str, str]]:
    """
    :param task: a task of ``simplepol_envs.TASKS`` (``"Hopper"``)
    :return: ``(id, configuration, keyword arguments)`` per configuration, in the declaration's order
    """
    import simplepol_envs

    _, configurations = simplepol_envs.TASKS[task]
    rows = []
    for name, kwargs in configurations.items():
        arguments = ", ".join(f"{key}={value!r}" for key, value in kwargs.items()) or "(the class defaults)"
        rows.append((simplepol_envs.env_id(task, name), name, arguments))
    return rows


class ConfigurationsDirective(SphinxDirective):
    """``simplepol-configurations TASK``: the table of the task's configurations."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        import simplepol_envs

        entry_point = simplepol_envs.TASKS[self.arguments[0]][0]
        lines = [
            f"Class ``{entry_point.replace(':', '.')}``; every id has ``max_episode_steps=1000``.",
            "",
            "| id | configuration | keyword arguments |",
            "|---|---|---|",
        ]
        lines += [
            f"| `{env}` | {name} | `{arguments}` |" for env, name, arguments in configuration_rows(self.arguments[0])
        ]
        container = nodes.container()
        self.state.nested_parse(StringList(lines, source="simplepol_envs.TASKS"), self.content_offset, container)
        return container.children


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("simplepol-configurations", ConfigurationsDirective)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
