"""Sphinx configuration of the documentation site: the markdown pages of docs/ (MyST) and the API from the
docstrings (autodoc, napoleon).

    pip install -e ".[docs]"
    sphinx-build -W --keep-going -b html docs docs/_build/html
"""
from __future__ import annotations

from importlib.metadata import metadata
from pathlib import Path, PurePosixPath

from docutils import nodes
from sphinx import addnodes
from sphinx.transforms import SphinxTransform
from sphinx.util import logging

import torchrl_hgat

ROOT = Path(__file__).resolve().parent.parent

project = "torchrl-hgat"
author = "torchrl-hgat contributors"
release = version = torchrl_hgat.__version__

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon"]
source_suffix = {".md": "markdown"}
root_doc = "index"
# docs/README.md is the folder's page on GitHub; the site's front page is index.md
exclude_patterns = ["_build", "README.md"]

# GitHub's heading anchors, so that a link such as training.md#algorithm--model works on GitHub and here
myst_heading_anchors = 6
myst_heading_slug_func = "github"

autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
# single backticks in a docstring (markdown's inline code) read as code, not as reST's italic "interpreted text"
default_role = "literal"
napoleon_google_docstring = True
napoleon_numpy_docstring = False

html_theme = "furo"
html_title = f"torchrl-hgat {release}"

#: where the repository's files are browsed (links to files outside docs/ go there): the installed package's
#: [project.urls] Source (or Repository) of pyproject.toml, or -D repository_url=...; empty: none
_urls = dict(u.split(", ", 1) for u in metadata("torchrl-hgat").get_all("Project-URL") or ())
repository_url = _urls.get("Source") or _urls.get("Repository") or ""
repository_branch = "main"
logger = logging.getLogger(__name__)


class RepositoryLinks(SphinxTransform):
    """Links of the markdown pages to files of the repository outside docs/ (``../examples/quickstart.py``,
    ``../benchmarks/results/x/``): on GitHub they are relative links that work as written; the site holds docs/
    only, where MyST would make a downloadable copy of a file and a missing reference of a folder. This turns each
    into a link to that path in the source repository (``repository_url``), or into plain text where no repository
    is configured. A link to a path that does not exist is a warning (an error under -W), as a broken link should be.

    It runs on each page as it is read, before Sphinx resolves references and collects downloads; links between
    pages, anchors and images are left to MyST and Sphinx."""

    default_priority = 100

    def apply(self) -> None:
        srcdir = Path(self.env.srcdir).resolve()
        page_dir = Path(self.env.doc2path(self.env.docname)).resolve().parent
        for node in list(self.document.findall(lambda n: isinstance(n, (addnodes.download_reference,
                                                                             addnodes.pending_xref)))):
            if node.get("reftype") != "myst":
                continue  # not a markdown link
            if node.get("refdomain") == "doc":  # a markdown file: a page of the site, or one outside it
                if node["reftarget"] in self.env.found_docs:
                    continue
                files = [srcdir / (node["reftarget"] + suffix) for suffix in self.config.source_suffix]
                path = next((f.resolve() for f in files if f.exists()), files[0].resolve())
                anchor = node.get("reftargetid") or ""
            else:  # a file MyST would copy as a download, or a path it cannot resolve (a folder)
                target, _, anchor = node["reftarget"].partition("#")
                # relative to the file the link is written in: the page, or a file it includes (../CHANGELOG.md)
                path = (Path(node.source).parent if node.source else page_dir).joinpath(target).resolve()
                if path.is_relative_to(srcdir) and path != srcdir:
                    continue  # inside docs/: MyST's own handling (and its warning where broken)
            if not path.is_relative_to(ROOT):
                logger.warning(f"link outside the repository: {node['reftarget']}", location=node)
                continue
            if not path.exists():
                logger.warning(f"link to a path that does not exist: {node['reftarget']}", location=node)
            rel = PurePosixPath(path.relative_to(ROOT).as_posix())
            node.replace_self(self._link(node, rel, path.is_dir(), anchor))

    def _link(self, node, rel: PurePosixPath, is_dir: bool, anchor: str) -> nodes.Node:
        children = [child.deepcopy() for child in node.children]
        url = self.config.repository_url.rstrip("/")
        if url:
            uri = f"{url}/{'tree' if is_dir else 'blob'}/{self.config.repository_branch}/{rel}"
            return nodes.reference("", "", *children, refuri=uri + (f"#{anchor}" if anchor else ""),
                                   internal=False)
        text = nodes.inline("", "", *children)
        if text.astext() not in (str(rel), f"{rel}/", node["reftarget"]):
            return nodes.inline("", "", text, nodes.Text(" ("), nodes.literal(str(rel), str(rel)), nodes.Text(")"))
        return text


def setup(app):
    app.add_config_value("repository_url", repository_url, "env", str)
    app.add_config_value("repository_branch", repository_branch, "env", str)
    app.add_transform(RepositoryLinks)
