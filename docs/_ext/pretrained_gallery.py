"""
The ``pretrained-gallery`` directive: the shipped policies' table, how each was trained and their filmstrips, as
``sb3-npg-pretrained gallery`` writes them into the README, rendered at build time from the catalog.
"""

from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective


class PretrainedGalleryDirective(SphinxDirective):
    """``pretrained-gallery``: the catalog's gallery; its argument is the filmstrips' folder relative to the page."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        from sb3_npg import pretrained
        from sb3_npg.pretrained.gallery import filmstrip_start, image_name, markdown

        entries = pretrained.available()
        folder = self.arguments[0].rstrip("/")
        images = {
            (entry.env_id, entry.policy): f"{folder}/{image_name(entry)}"
            for entry in entries
            if filmstrip_start(entry) is not None
        }
        text = markdown(entries, images)
        container = nodes.container()
        self.state.nested_parse(
            StringList(text.splitlines(), source="sb3_npg.pretrained"), self.content_offset, container
        )
        return container.children


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("pretrained-gallery", PretrainedGalleryDirective)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
