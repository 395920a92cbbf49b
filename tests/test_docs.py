"""The documentation's links hold: README.md, docs/*.md and results/**/README.md.

Every relative Markdown link and image (``[x](path)``, ``![x](path)``) resolves to a file relative
to the page that holds it, every ``#anchor`` to a heading of its target page (GitHub's slugs),
every ``bin/NAME.py`` a page names exists, and the README stays a front door (under 260 lines).
No emulator, no JAX: plain text.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README_MAX_LINES = 260

FENCE = re.compile(r"^ {0,3}(```|~~~).*?^ {0,3}\1[^\n]*$", re.M | re.S)
INLINE_CODE = re.compile(r"`[^`\n]*`")
COMMENT = re.compile(r"<!--.*?-->", re.S)
# [text](target) and ![alt](target); the text may hold one level of brackets or an image.
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^ {0,3}(#{1,6})\s+(.*?)\s*#*\s*$", re.M)
BIN_SCRIPT = re.compile(r"(?<![\w./-])bin/([A-Za-z0-9_-]+\.py)\b")
EXTERNAL = ("http://", "https://", "mailto:")
PLACEHOLDERS = {"NAME.py"}  # "every bin/NAME.py": a pattern, not a script


def markdown_files() -> list[Path]:
    files = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
             *sorted((ROOT / "results").glob("**/README.md"))]
    return [f for f in files if f.is_file()]


def prose(text: str) -> str:
    """The text without fenced code blocks, inline code and HTML comments: what renders as links."""
    return INLINE_CODE.sub("", FENCE.sub("", COMMENT.sub("", text)))


def links(text: str) -> list[str]:
    return [t for t in LINK.findall(prose(text)) if not t.startswith(EXTERNAL)]


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: markup and punctuation dropped, lower case, spaces to hyphens."""
    heading = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link's text only
    heading = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return heading.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for _, title in HEADING.findall(FENCE.sub("", COMMENT.sub("", path.read_text(encoding="utf-8")))):
        base = slug(title)
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def broken_links(page: Path) -> list[str]:
    """Every link of ``page`` that names no file (or no heading), as 'target: why'."""
    problems = []
    for target in links(page.read_text(encoding="utf-8")):
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            problems.append(f"{target}: no such file {dest}")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            problems.append(f"{target}: no heading #{anchor} in {dest.name}")
    return problems


def ids(files):
    return [str(f.relative_to(ROOT)) for f in files]


PAGES = markdown_files()


def test_the_pages_are_found():
    names = ids(PAGES)
    assert "README.md" in names and any(n.startswith("docs/") for n in names), names


@pytest.mark.parametrize("page", PAGES, ids=ids(PAGES))
def test_every_relative_link_resolves(page):
    problems = broken_links(page)
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("page", PAGES, ids=ids(PAGES))
def test_every_bin_script_named_exists(page):
    named = set(BIN_SCRIPT.findall(page.read_text(encoding="utf-8"))) - PLACEHOLDERS
    missing = sorted(n for n in named if not (ROOT / "bin" / n).is_file())
    assert not missing, f"{page.name} names bin/{', bin/'.join(missing)}, not in bin/"


def test_every_docs_page_is_linked_from_the_readme():
    linked = {(ROOT / t.partition("#")[0]).resolve() for t in links((ROOT / "README.md").read_text(encoding="utf-8"))}
    pages = [p for p in sorted((ROOT / "docs").glob("*.md")) if p.name != "README.md"]
    assert [p.name for p in pages if p.resolve() not in linked] == []


def test_the_readme_is_a_front_door():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").count("\n")
    assert lines < README_MAX_LINES, f"README.md has {lines} lines: move the detail into docs/"


# The checker itself: it must see a broken link, a broken anchor and a missing script.

def test_the_checker_sees_what_is_broken(tmp_path):
    (tmp_path / "there.md").write_text("# A heading, with `code`\n\ntext\n")
    (tmp_path / "fig.png").write_bytes(b"")
    page = tmp_path / "page.md"
    page.write_text("[ok](there.md) ![ok](fig.png) [ok](there.md#a-heading-with-code) [web](https://x.org/a)\n"
                    "[gone](missing.md) ![gone](missing.png) [bad anchor](there.md#nowhere) [self](#nowhere)\n"
                    "```sh\n[not a link](in-code.md)\n# not a heading\n```\n")
    problems = broken_links(page)
    assert [p.split(":")[0] for p in problems] == ["missing.md", "missing.png", "there.md#nowhere", "#nowhere"]


def test_slugs_follow_github():
    assert slug("The paper's comparison at this machine's scale (2026-12-16)") == \
        "the-papers-comparison-at-this-machines-scale-2026-12-16"
    assert slug("Measure it: `bin/bench.py learn` reports the flag") == "measure-it-binbenchpy-learn-reports-the-flag"
    assert slug("Every run of 300,000 agent steps") == "every-run-of-300000-agent-steps"


# The public imports the README and the docs show keep working (issue 36: the package was laid out anew).

def shown_imports(text: str) -> list[str]:
    """Every ``from jax_mario... import a, b`` line and every dotted ``jax_mario.x.y`` name a page shows."""
    lines = re.findall(r"from (jax_mario[\w.]*) import ([\w, ]+)", text)
    names = [f"{module}:{name.strip()}" for module, names in lines for name in names.split(",") if name.strip()]
    dotted = re.findall(r"`(jax_mario(?:\.\w+)+)", text)
    return names + dotted


def resolves(shown: str) -> bool:
    """Whether ``module:name`` or ``jax_mario.a.b.attr`` names something that exists."""
    if ":" in shown:
        module, name = shown.split(":")
        return hasattr(importlib.import_module(module), name)
    parts = shown.split(".")
    for i in range(len(parts), 0, -1):  # the longest importable prefix, then attributes
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def test_the_imports_the_docs_show_work():
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    shown = sorted({s for page in pages for s in shown_imports(page.read_text())})
    assert len(shown) >= 8  # the learner's face, make_env, the config, load_params, QNetwork, ...
    assert [s for s in shown if not resolves(s)] == []


def test_the_import_checker_sees_a_gone_name():
    shown = shown_imports("`jax_mario.learner.QNetwork` and `jax_mario.networks.QNetwork`\n"
                          "from jax_mario.learner import create_state, no_such_thing\n")
    assert [resolves(s) for s in shown] == [True, False, True, False]
