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


def hyperparameter_rows(algorithm: type) -> list[tuple[str, str, str, str]]:
    """
    :param algorithm: the algorithm class (``sb3_npg.NPG``)
    :return: ``(name, default, what it must be, meaning)`` per hyperparameter of the declaration
        (:data:`sb3_npg.hyperparameters.HYPERPARAMETER_RULES`), in its order
    :raises ValueError: naming a declared hyperparameter that the constructor lacks or its docstring does not document
    """
    from sb3_npg.hyperparameters import HYPERPARAMETER_RULES

    params = documented_params(algorithm.__doc__ or "")
    signature = inspect.signature(algorithm.__init__).parameters
    rows = []
    for name, rule in HYPERPARAMETER_RULES.items():
        if name not in signature or name not in params:
            raise ValueError(f"{algorithm.__name__}.{name} is declared but not a documented constructor argument")
        default = signature[name].default
        rows.append(
            (name, "" if default is inspect.Parameter.empty else f"``{default!r}``", rule.expected, params[name])
        )
    return rows


class HyperparametersDirective(SphinxDirective):
    """``.. npg-hyperparameters::``: the table of NPG's hyperparameters."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        from sb3_npg import NPG

        lines = [
            ".. list-table::",
            "   :header-rows: 1",
            "   :widths: 15 12 23 50",
            "",
            "   * - parameter",
            "     - default",
            "     - must be",
            "     - meaning",
        ]
        for name, default, expected, meaning in hyperparameter_rows(NPG):
            lines += [f"   * - ``{name}``", f"     - {default}", f"     - {expected}", f"     - {meaning}"]
        container = nodes.container()
        self.state.nested_parse(StringList(lines, source="sb3_npg.NPG"), self.content_offset, container)
        return container.children


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("npg-hyperparameters", HyperparametersDirective)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
