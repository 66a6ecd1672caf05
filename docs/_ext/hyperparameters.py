"""
The ``npg-hyperparameters`` directive: NPG's parameter table (name, default, meaning), rendered from
``NPG.__init__``'s signature and its documented ``:param:`` entries, so that the page never restates them.
"""

import inspect
import re
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective

#: Constructor arguments that are not hyperparameters: what to train, where to log, how to build.
NOT_HYPERPARAMETERS = (
    "self",
    "policy",
    "env",
    "tensorboard_log",
    "verbose",
    "device",
    "monitor_wrapper",
    "_init_setup_model",
)


def documented_params(docstring: str) -> dict[str, str]:
    """
    :param docstring: a docstring in SB3's ``:param name: text`` form (continuation lines indented)
    :return: parameter name -> its text, continuation lines joined
    """
    params: dict[str, str] = {}
    name = None
    for line in inspect.cleandoc(docstring).splitlines():
        match = re.match(r":param (\w+):\s*(.*)", line)
        if match:
            name = match.group(1)
            params[name] = match.group(2)
        elif name is not None and line.startswith(" ") and line.strip():
            params[name] += " " + line.strip()
        else:
            name = None
    return params


def hyperparameter_rows(algorithm: type) -> list[tuple[str, str, str]]:
    """
    :param algorithm: the algorithm class (``sb3_npg.NPG``)
    :return: ``(name, default, meaning)`` per hyperparameter, in the signature's order
    :raises ValueError: naming a hyperparameter that the docstring does not document
    """
    params = documented_params(algorithm.__doc__ or "")
    rows = []
    for name, parameter in inspect.signature(algorithm.__init__).parameters.items():
        if name in NOT_HYPERPARAMETERS:
            continue
        if name not in params:
            raise ValueError(f"{algorithm.__name__}.{name} has no :param: entry in the class docstring")
        default = "" if parameter.default is inspect.Parameter.empty else f"``{parameter.default!r}``"
        rows.append((name, default, params[name]))
    return rows


class HyperparametersDirective(SphinxDirective):
    """``.. npg-hyperparameters::``: the table of NPG's hyperparameters."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        from sb3_npg import NPG

        lines = [
            ".. list-table::",
            "   :header-rows: 1",
            "   :widths: 15 15 70",
            "",
            "   * - parameter",
            "     - default",
            "     - meaning",
        ]
        for name, default, meaning in hyperparameter_rows(NPG):
            lines += [f"   * - ``{name}``", f"     - {default}", f"     - {meaning}"]
        container = nodes.container()
        self.state.nested_parse(StringList(lines, source="sb3_npg.NPG"), self.content_offset, container)
        return container.children


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("npg-hyperparameters", HyperparametersDirective)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
