"""
The ``command-help`` directive: a command's ``--help`` text, generated at build time from its own parser, for the
commands whose parser is built inside their ``parse_args(argv)`` (no function returns the parser for
sphinx-argparse).

    .. command-help:: simplepol_envs.getup:parse_args
       :prog: simplepol-getup
"""

import contextlib
import importlib
import io
import os
import sys
from typing import Any

from docutils import nodes
from docutils.parsers.rst import directives
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective


def help_text(target: str, prog: str, argv: list[str]) -> str:
    """
    :param target: ``module:function``, a function taking ``argv`` that parses it with argparse
    :param prog: the program name to show in the usage line
    :param argv: the arguments that ask for the help (``["--help"]``, or a subcommand's)
    :return: what the parser prints for them
    :raises RuntimeError: if the function does not exit with the help
    """
    module_name, function_name = target.split(":")
    function = getattr(importlib.import_module(module_name), function_name)
    out = io.StringIO()
    saved, columns = sys.argv, os.environ.get("COLUMNS")
    sys.argv = [prog]
    os.environ["COLUMNS"] = "110"  # argparse wraps to the terminal's width: the same page on every machine
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
            function(argv)
    except SystemExit as stop:
        if stop.code not in (0, None):
            raise RuntimeError(f"{target}({argv}) exited with {stop.code}") from None
    else:
        raise RuntimeError(f"{target}({argv}) did not print a help and exit")
    finally:
        sys.argv = saved
        if columns is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = columns
    return out.getvalue().rstrip()


class CommandHelpDirective(SphinxDirective):
    """``.. command-help:: module:function``: the command's help as a literal block."""

    required_arguments = 1
    option_spec = {"prog": directives.unchanged_required, "args": directives.unchanged}

    def run(self) -> list[nodes.Node]:
        argv = self.options.get("args", "--help").split()
        text = help_text(self.arguments[0], self.options["prog"], argv)
        return [nodes.literal_block(text, text, language="text")]


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("command-help", CommandHelpDirective)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
