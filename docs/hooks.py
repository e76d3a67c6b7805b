"""MkDocs hooks of the manual (mkdocs.yml ``hooks:``).

* ``docs/cli.md`` holds the marker ``<!-- swarm-cli-help -->``; at build time it is replaced by
  every subcommand's ``--help`` text, taken from ``agents.cli.build_parser()``, so the printed
  reference of the command line cannot drift from the parser.
* The pages link files of the repository outside ``docs/`` as ``../PATH`` (so the links work on
  the forge without a build). Each such file is copied into the site as ``repo/PATH`` and the link
  rewritten to it, so that ``mkdocs build --strict`` still checks every link.
* The docstrings cross-reference in Sphinx's roles (``:func:`run```, ``:class:`~agents.outcome.Run```),
  which mkdocstrings prints as they are; the API reference shows them as code (``~`` keeps the
  last name only, as Sphinx does).
"""

from __future__ import annotations

import argparse
import os
import re
from pathlib import Path

from mkdocs.structure.files import File

MARKER = "<!-- swarm-cli-help -->"
ROOT = Path(__file__).resolve().parents[1]
REPO_LINK = re.compile(r"\]\(\.\./([^)#\s]+)(#[^)\s]*)?\)")
_linked: set[str] = set()
SPHINX_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|attr|data|exc|obj|const):<code>(~?)([^<]*)</code>")


def cli_reference() -> str:
    """Return Markdown with the ``--help`` of ``swarm`` and of each of its subcommands."""
    os.environ["COLUMNS"] = "100"  # argparse wraps to the terminal; fix the width of the text
    from agents.cli import build_parser

    parser = build_parser()
    parts = ["## `swarm --help`\n", "```\n" + parser.format_help().rstrip() + "\n```\n"]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                parts += [f"## `swarm {name} --help`\n", "```\n" + sub.format_help().rstrip() + "\n```\n"]
    return "\n".join(parts)


def _repo_targets(config) -> set[str]:
    found = set()
    for md in Path(config["docs_dir"]).glob("*.md"):
        for m in REPO_LINK.finditer(md.read_text(encoding="utf-8")):
            found.add(m.group(1))
    return found


def on_files(files, config):
    _linked.clear()
    for path in sorted(_repo_targets(config)):
        if (ROOT / path).is_file():
            _linked.add(path)
            files.append(File.generated(config, "repo/" + path, abs_src_path=str(ROOT / path)))
    return files


def on_page_markdown(markdown, page, config, files):
    def repl(m):
        path = m.group(1)
        if path in _linked:
            return f"](repo/{path}{m.group(2) or ''})"
        return m.group(0)  # left for mkdocs to report

    markdown = REPO_LINK.sub(repl, markdown)
    if MARKER in markdown:
        markdown = markdown.replace(MARKER, cli_reference())
    return markdown


def on_page_content(html, page, config, files):
    def repl(m):
        name = m.group(2).rsplit(".", 1)[-1] if m.group(1) else m.group(2)
        return f"<code>{name}</code>"

    return SPHINX_ROLE.sub(repl, html)
