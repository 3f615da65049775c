"""mkdocs hooks of the jifem site (mkdocs.yml).

- The repository files outside ``docs/`` that the site shows (the notebooks, benchmarks/README.md and
  its figures) join it at their repository path; ``docs/X`` is the site's ``X``.
- Links in every page are written against the repository (``docs/paper.md`` links
  ``../benchmarks/README.md``, as GitHub reads it); they are rewritten to the site's paths, so that
  one link works in both and the strict build still fails on a link to a missing file.
- ``docs/reference/cli.md``'s marker ``<!-- jifem --help -->`` becomes the ``--help`` of ``jifem``
  and of every subcommand, from the parser itself (``jifem.cli.build_parser``; no JAX imported).
"""

from __future__ import annotations

import argparse
import glob
import os
import posixpath
import re

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: Repository files outside docs/ that the site shows, each at its repository path.
EXTRA = ("notebooks/*.ipynb", "benchmarks/README.md", "benchmarks/README_eig.md",
         "benchmarks/figures/*.png", "benchmarks/results/*.png")
CLI_MARKER = "<!-- jifem --help -->"
#: Width of the generated help text, columns.
HELP_COLUMNS = 100
_LINK = re.compile(r"(\]\()([^)\s]+)(\))")


def _extra_paths() -> list[str]:
    out = []
    for pattern in EXTRA:
        out += sorted(os.path.relpath(p, ROOT).replace(os.sep, "/")
                      for p in glob.glob(os.path.join(ROOT, pattern)))
    return out


@event_priority(100)  # before mkdocs-jupyter's on_files, which marks the notebooks as pages
def on_files(files, config):
    for path in _extra_paths():
        files.append(File(path, ROOT, config["site_dir"], config["use_directory_urls"]))
    return files


def _site_path(repo_path: str) -> str | None:
    """The site path of a repository file, or None where the site does not show it."""
    if repo_path.startswith("docs/"):
        return repo_path[len("docs/"):]
    return repo_path if repo_path in _extra_paths() or repo_path.startswith("notebooks/") else None


def _rewrite_links(markdown: str, page_repo: str, page_site: str) -> str:
    def fix(m):
        target = m.group(2)
        if re.match(r"^[a-z][a-z0-9+.-]*:|^#|^/", target):
            return m.group(0)
        path, hash_, anchor = target.partition("#")
        repo = posixpath.normpath(posixpath.join(posixpath.dirname(page_repo), path))
        site = _site_path(repo)
        if site is None:  # left as written: the strict build names it
            return m.group(0)
        rel = posixpath.relpath(site, posixpath.dirname(page_site) or ".")
        return f"{m.group(1)}{rel}{hash_}{anchor}{m.group(3)}"
    return _LINK.sub(fix, markdown)


def cli_help() -> str:
    """Markdown: ``jifem --help`` and ``jifem COMMAND --help`` of every subcommand."""
    os.environ["COLUMNS"] = str(HELP_COLUMNS)
    from jifem.cli import SUBCOMMANDS, build_parser  # noqa: PLC0415

    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    parts = [f"## `jifem`\n\n```text\n{parser.format_help().rstrip()}\n```\n"]
    for name in SUBCOMMANDS:
        parts.append(f"## `jifem {name}`\n\n```text\n{sub.choices[name].format_help().rstrip()}\n```\n")
    return "\n".join(parts)


def on_page_markdown(markdown, page, config, files):
    page_repo = os.path.relpath(page.file.abs_src_path, ROOT).replace(os.sep, "/")
    markdown = _rewrite_links(markdown, page_repo, page.file.src_uri)
    if CLI_MARKER in markdown:
        markdown = markdown.replace(CLI_MARKER, cli_help())
    return markdown
