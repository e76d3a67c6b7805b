"""The manual (docs/, mkdocs.yml) builds with ``mkdocs build --strict``: a broken link or anchor,
a page missing from the nav, or a docstring the API reference cannot render fails the build."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"


@pytest.mark.slow
def test_the_manual_builds_strict(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                          cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"})
    assert proc.returncode == 0, proc.stdout + proc.stderr
    cli = (tmp_path / "site" / "cli" / "index.html").read_text(encoding="utf-8")
    assert "swarm sweep --help" in cli and "--drop-foreign" in cli       # the generated --help
    assert (tmp_path / "site" / "api-reference" / "index.html").read_text(encoding="utf-8").count('id="agents.api.') >= 2


def test_the_readme_is_short_and_starts_with_the_quick_start():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) < 300
    first = [line for line in text.splitlines() if line.startswith("python3 -m venv")]
    assert first[:2] == ['python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/swarm run',
                         ('python3 -m venv .venv && .venv/bin/pip install -e ".[test]" && '
                          '.venv/bin/python -m pytest -n 2 --dist loadscope')]


def test_every_docs_page_is_linked_from_the_readme():
    text = README.read_text(encoding="utf-8")
    for page in sorted(DOCS.glob("*.md")):
        assert f"(docs/{page.name})" in text, page.name
