"""The documentation: every relative link and image in README.md and docs/ resolves to a
file of the repository, none leaves it, and CI runs exactly the README's test command.

In a git checkout "in the repository" means tracked by git (``git ls-files``), so a link
to a file that exists only in your working tree, or that ``.gitignore`` hides, fails
here before it fails for everyone else; outside a checkout (an unpacked sdist) the
files on disk are used. The built site is checked too, by ``mkdocs build --strict`` in
``.ci/run``; this test runs without mkdocs and also covers README.md, which is not part
of the site.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parent.parent

# [text](target) and ![alt](target), with an optional "title"; <img src="..."> and
# <a href="...">; reference definitions "[id]: target".
_INLINE = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_HTML = re.compile(r"<(?:img|a)\b[^>]*\b(?:src|href)=\"([^\"]+)\"", re.IGNORECASE)
_DEFINITION = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)", re.MULTILINE)
_FENCE = re.compile(r"^(\s*)(```|~~~).*?^\1\2\s*$", re.MULTILINE | re.DOTALL)
_CODE_SPAN = re.compile(r"(`+)(?:(?!\1).)+?\1", re.DOTALL)


def repository_files(root: Path) -> set[str] | None:
    """Paths tracked by git, relative to ``root`` ('/'-separated), or None outside git."""
    if shutil.which("git") is None or not (root / ".git").exists():
        return None
    out = subprocess.run(["git", "ls-files", "-z"], cwd=root, capture_output=True,
                         text=True, check=True).stdout
    return {p for p in out.split("\0") if p}


def markdown_files(root: Path, tracked: set[str] | None) -> list[str]:
    """README.md and every docs/**/*.md, relative to ``root``."""
    if tracked is not None:
        found = {p for p in tracked if p == "README.md"
                 or (p.startswith("docs/") and p.endswith(".md"))}
        # A page that is written but not yet added is still a page to check.
        found |= {p.relative_to(root).as_posix() for p in (root / "docs").rglob("*.md")}
    else:
        found = {p.relative_to(root).as_posix() for p in (root / "docs").rglob("*.md")}
    if (root / "README.md").is_file():
        found.add("README.md")
    return sorted(p for p in found if (root / p).is_file())


def link_targets(text: str) -> list[str]:
    """Every link or image target of a Markdown text, outside code blocks and spans."""
    text = _FENCE.sub("", text)
    text = _CODE_SPAN.sub("", text)
    return ([m.group(1) for m in _INLINE.finditer(text)]
            + [m.group(1) for m in _HTML.finditer(text)]
            + [m.group(1) for m in _DEFINITION.finditer(text)])


def broken_links(root: Path, tracked: set[str] | None = None) -> list[str]:
    """``"file: target (why)"`` for each relative link or image that does not resolve.

    External links (``https:``, ``mailto:`` ...) and links within the page (``#anchor``)
    are skipped; the anchor and query of a relative link are dropped, its path must be a
    file or folder on disk, tracked by git when ``tracked`` is given, and must not leave
    the repository.
    """
    tracked_dirs = None
    if tracked is not None:
        tracked_dirs = {"."} | {os.path.dirname(p) or "." for p in tracked}
        for p in list(tracked_dirs):
            while p not in (".", ""):
                p = os.path.dirname(p) or "."
                tracked_dirs.add(p)
    bad = []
    for md in markdown_files(root, tracked):
        text = (root / md).read_text(encoding="utf-8")
        for target in link_targets(text):
            if re.match(r"^[A-Za-z][A-Za-z0-9+.-]*:", target) or target.startswith("#"):
                continue
            path = unquote(target.split("#", 1)[0].split("?", 1)[0])
            if not path:
                continue
            if path.startswith("/"):
                bad.append(f"{md}: {target} (absolute path; use a relative link)")
                continue
            resolved = os.path.normpath(os.path.join(os.path.dirname(md), path))
            resolved = resolved.replace(os.sep, "/")
            if resolved == ".." or resolved.startswith("../"):
                bad.append(f"{md}: {target} (outside the repository)")
            elif not (root / resolved).exists():
                bad.append(f"{md}: {target} (missing)")
            elif (tracked is not None and resolved not in tracked
                  and resolved not in tracked_dirs):
                bad.append(f"{md}: {target} (not tracked by git)")
    return bad


def test_every_relative_link_and_image_in_readme_and_docs_is_in_the_repository() -> None:
    assert broken_links(ROOT, repository_files(ROOT)) == []


def test_the_link_check_finds_missing_untracked_outside_and_absolute_targets(tmp_path) -> None:
    (tmp_path / "docs" / "sub").mkdir(parents=True)
    (tmp_path / "docs" / "figure.png").write_bytes(b"png")
    (tmp_path / "docs" / "sub" / "page.md").write_text("# page\n")
    (tmp_path / "README.md").write_text(
        "[ok](docs/sub/page.md#a-heading) ![ok](docs/figure.png) [ok](https://x.org/a.md)\n"
        "[ok](#local) `[in code](missing-in-code.md)`\n"
        "[gone](docs/missing.md) ![gone](docs/missing.png \"a title\")\n"
        "[out](../shared/MODEL.md) [abs](/docs/figure.png)\n"
        "<img src=\"docs/absent.svg\">\n\n[ref]: docs/also-missing.md\n"
        "```bash\ncat [not a link](nowhere.md)\n```\n"
    )
    (tmp_path / "docs" / "sub" / "index.md").write_text("[up](../figure.png) [new](new.md)\n")
    (tmp_path / "docs" / "sub" / "new.md").write_text("untracked\n")
    (tmp_path / "docs" / "gone.md").write_text("[here](sub/page.md)\n")
    # Tracked but deleted in the working tree: a missing target, and not a page to read.
    tracked = {"README.md", "docs/figure.png", "docs/sub/page.md", "docs/sub/index.md",
               "docs/gone.md", "docs/deleted.md", "docs/deleted.png"}
    (tmp_path / "docs" / "sub" / "page.md").write_text("[x](../deleted.png)\n")
    assert sorted(broken_links(tmp_path, tracked)) == sorted([
        "README.md: docs/missing.md (missing)",
        "README.md: docs/missing.png (missing)",
        "README.md: ../shared/MODEL.md (outside the repository)",
        "README.md: /docs/figure.png (absolute path; use a relative link)",
        "README.md: docs/absent.svg (missing)",
        "README.md: docs/also-missing.md (missing)",
        "docs/sub/index.md: new.md (not tracked by git)",
        "docs/sub/page.md: ../deleted.png (missing)",
    ])
    # Outside a checkout the files on disk count.
    assert "docs/sub/index.md: new.md (missing)" not in broken_links(tmp_path, None)


def _bash_blocks(text: str) -> list[str]:
    return re.findall(r"^```bash\n(.*?)^```", text, re.MULTILINE | re.DOTALL)


def test_ci_runs_exactly_the_readme_test_command() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    quickstart = readme.split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    commands = [b.strip() for b in _bash_blocks(quickstart)]
    assert len(commands) == 2, "the Quickstart has exactly two commands"
    main_command, test_command = commands
    assert "pam-eval --controller pismc" in main_command
    assert '-e . ' in main_command and "[" not in main_command, "the main command is light"
    assert "mkdocs build --strict" in test_command and "pytest" in test_command
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").strip().splitlines()
    assert ci[-1] == test_command


@pytest.mark.parametrize("page", ["README.md", "docs/index.md"])
def test_the_front_pages_say_what_the_rl_extra_adds_and_how_to_install_it(page: str) -> None:
    text = (ROOT / page).read_text(encoding="utf-8")
    assert "stable-baselines3" in text and "torch" in text
    assert 'pip install "pam-gym[rl]"' in text
    assert 'pip install -c constraints.txt -e ".[rl]"' in text
