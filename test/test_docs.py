"""The documentation holds together: README length, links, commands, self-containment.

* the README stays a first screen for newcomers (at most 200 lines);
* every relative link and image in the README and in ``docs/`` names a file of this
  repository that exists, and every ``#anchor`` a heading of that file;
* no tracked text file points outside the repository (the paper's reading notes, the
  shared folder) or mentions an issue number;
* every ``hyst-vsc <command>`` the README and ``docs/`` show is a command of the CLI, and
  the user guide shows every command;
* the parameter table of the ROS guide is the one the parameters' specs generate.

Only files are read (and ``git ls-files`` run); rclpy is imported, never initialised.
"""

from __future__ import annotations

import re
import subprocess
import unicodedata
from pathlib import Path

import pytest

from hyst_vsc_ros.cli import COMMANDS

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOC_PAGES = sorted((ROOT / "docs").glob("*.md"))
MARKDOWN = [README, *DOC_PAGES]

# Built from pieces so that this file does not match its own patterns.
FORBIDDEN = [
    ("a path to the shared folder", re.compile(re.escape("../" + "shared"))),
    ("a machine path to the shared folder", re.compile(re.escape("/work/" + "shared"))),
    ("the paper's reading notes", re.compile(re.escape("NOTES" + ".md"), re.IGNORECASE)),
    ("an issue number", re.compile(r"\bissues?\s*(?:#|no\.?\s*)?\d+", re.IGNORECASE)),
]
# Directories that are never part of the repository's text, for the fallback walk.
_NOT_SOURCE = {".git", ".venv", "build", "install", "log", "runs", "__pycache__"}

_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_FENCE = re.compile(r"^(```|~~~).*?^\1", re.MULTILINE | re.DOTALL)
_INLINE_CODE = re.compile(r"`([^`]+)`")
_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$", re.MULTILINE)
# a command line starting with hyst-vsc (after an optional prompt or .venv/bin/)
_COMMAND = re.compile(r"^\s*(?:\$\s+)?(?:\.venv/bin/)?hyst-vsc\s+([a-z][a-z0-9-]*)", re.MULTILINE)


def _prose(text: str) -> str:
    """Markdown without fenced code blocks and inline code (links there are not links)."""
    return _INLINE_CODE.sub("", _FENCE.sub("", text))


def _links(path: Path) -> list[str]:
    return _LINK.findall(_prose(path.read_text(encoding="utf-8")))


def _commands(path: Path) -> set[str]:
    """The subcommands of the ``hyst-vsc`` command lines in code blocks and inline code."""
    text = path.read_text(encoding="utf-8")
    spans = [block.group(0) for block in _FENCE.finditer(text)]
    spans += _INLINE_CODE.findall(_FENCE.sub("", text))
    return {name for span in spans for name in _COMMAND.findall(span)}


def _slug(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation dropped, spaces to '-'."""
    text = re.sub(r"[`*_]|<[^>]+>", "", heading).strip().lower()
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", text)
    kept = "".join(ch for ch in text if ch in " -_" or unicodedata.category(ch)[0] in ("L", "N"))
    return kept.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for _level, heading in _HEADING.findall(_FENCE.sub("", path.read_text(encoding="utf-8"))):
        slug = _slug(heading)
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def _tracked_files() -> list[Path]:
    try:
        listed = subprocess.run(
            ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True, timeout=30
        ).stdout
    except (OSError, subprocess.CalledProcessError, subprocess.TimeoutExpired):
        # not a git checkout: every file outside the build and environment directories
        return [
            p
            for p in ROOT.rglob("*")
            if p.is_file()
            and not _NOT_SOURCE.intersection(p.relative_to(ROOT).parts)
            and not any(part.endswith(".egg-info") for part in p.relative_to(ROOT).parts)
        ]
    return [ROOT / name for name in listed.decode().split("\0") if name]


def _text(path: Path) -> str | None:
    try:
        data = path.read_bytes()
    except OSError:
        return None  # listed by git but deleted in the work tree
    if b"\0" in data[:8192]:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


# ---------------------------------------------------------------------- the tests
def test_readme_is_at_most_200_lines():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines; move details to docs/"


def test_the_docs_pages_exist():
    names = {p.name for p in DOC_PAGES}
    for page in (
        "user-guide.md",
        "ros-guide.md",
        "log-format.md",
        "paper-and-code.md",
        "benchmarks.md",
    ):
        assert page in names, f"docs/{page} is missing"


@pytest.mark.parametrize("page", MARKDOWN, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_name_existing_files_and_headings(page: Path):
    problems = []
    for target in _links(page):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # https:, mailto:, ...
            continue
        file_part, _, anchor = target.partition("#")
        dest = (page.parent / file_part).resolve() if file_part else page
        if not dest.is_relative_to(ROOT):
            problems.append(f"{target}: outside the repository")
            continue
        if not dest.exists():
            problems.append(f"{target}: no such file")
            continue
        if anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            problems.append(f"{target}: no heading #{anchor} in {dest.name}")
    assert not problems, f"{page.relative_to(ROOT)}: " + "; ".join(problems)


def test_the_link_checker_sees_links_and_headings():
    """The helpers above find what they must (so an empty result cannot pass silently)."""
    assert "docs/user-guide.md" in _links(README)
    assert _slug("What `ros2 bag info` shows") == "what-ros2-bag-info-shows"
    assert _slug("5. Section 5, reproduced") == "5-section-5-reproduced"
    assert _slug("Node timing at 1 kHz") == "node-timing-at-1-khz"  # digits and units kept
    assert _links(README) and all(_links(p) for p in DOC_PAGES if p.name == "user-guide.md")


def test_no_tracked_text_points_outside_the_repository_or_to_issues():
    files = _tracked_files()
    assert README in files and Path(__file__).resolve() in files
    hits = []
    for path in files:
        text = _text(path)
        if text is None:
            continue
        for what, pattern in FORBIDDEN:
            for match in pattern.finditer(text):
                line = text.count("\n", 0, match.start()) + 1
                hits.append(f"{path.relative_to(ROOT)}:{line}: {what} ({match.group(0)!r})")
    assert not hits, "\n".join(hits)


def test_the_forbidden_patterns_match_what_they_describe():
    samples = {
        "a path to the shared folder": "see ../" + "shared/paper",
        "a machine path to the shared folder": "/work/" + "shared/STYLE.md",
        "the paper's reading notes": "as in " + "NOTES" + ".md",
        "an issue number": "the metrics of " + "issue " + "3",
    }
    for what, pattern in FORBIDDEN:
        assert pattern.search(samples[what]), what
    assert not FORBIDDEN[3][1].search("issue tracking systems")  # LICENSE wording


@pytest.mark.parametrize("page", MARKDOWN, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_hyst_vsc_command_shown_exists(page: Path):
    shown = _commands(page)
    unknown = sorted(shown - set(COMMANDS))
    assert not unknown, (
        f"{page.relative_to(ROOT)} shows hyst-vsc {', '.join(unknown)}, "
        f"not among the CLI's commands {sorted(COMMANDS)}"
    )


def test_the_readme_shows_commands_and_the_user_guide_shows_every_command():
    assert {"bringup", "simulate", "play"} <= _commands(README)
    guide = _commands(ROOT / "docs" / "user-guide.md")
    missing = sorted(set(COMMANDS) - guide)
    assert not missing, f"docs/user-guide.md does not show hyst-vsc {', '.join(missing)}"


def test_the_ros_guide_parameter_table_is_the_generated_one():
    """docs/ros-guide.md holds the table ``python -m hyst_vsc_ros.nodes.parameters`` prints."""
    pytest.importorskip("rclpy")
    from hyst_vsc_ros.nodes.parameters import parameter_table

    table = parameter_table()
    assert table.count("\n") > 40  # every parameter of the three nodes
    guide = (ROOT / "docs" / "ros-guide.md").read_text(encoding="utf-8")
    assert table in guide, (
        "the parameter table of docs/ros-guide.md differs from the parameters' specs; "
        "paste the output of `python -m hyst_vsc_ros.nodes.parameters`"
    )


_DOC_POINTER = re.compile(r"\bdocs/([A-Za-z0-9_-]+\.md)(?:#([a-z0-9-]+))?")


def test_docs_pages_named_in_the_code_exist():
    """Every ``docs/<page>.md`` (and ``#anchor``) a tracked source file names exists."""
    problems, seen = [], 0
    for path in _tracked_files():
        if path.suffix not in (".py", ".sh", ".yaml", ".toml", ".xml", ".cfg"):
            continue
        text = _text(path) or ""
        for match in _DOC_POINTER.finditer(text):
            seen += 1
            page, anchor = ROOT / "docs" / match.group(1), match.group(2)
            if not page.exists():
                problems.append(f"{path.relative_to(ROOT)}: {match.group(0)}: no such page")
            elif anchor and anchor not in _anchors(page):
                problems.append(f"{path.relative_to(ROOT)}: {match.group(0)}: no such heading")
    assert seen > 5, "the pointer pattern found nothing"
    assert not problems, "\n".join(problems)


_MEASURED = re.compile(r"^Measured on: .*\bcommit [0-9a-f]{7,40}\b.*\b20\d\d-\d\d-\d\d\b.*"
                       r"\bmachine: .+\bload: .+", re.DOTALL)


def test_every_benchmark_table_says_where_it_was_measured():
    """Each table and output block of docs/benchmarks.md after its first section heading
    is preceded, since the previous one, by a ``Measured on:`` paragraph with the commit,
    the date, the machine and the load."""
    lines = (ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("## "))
    paragraphs: list[str] = []
    fence = False
    blocks = missing = 0
    for i in range(start, len(lines)):
        line = lines[i]
        opens = line.startswith("```") and not fence
        table = (not fence and line.startswith("|") and i + 1 < len(lines)
                 and re.match(r"^\|[\s:|-]+\|$", lines[i + 1]) is not None)
        if opens or table:
            blocks += 1
            if not any(_MEASURED.match(p) for p in paragraphs):
                missing += 1
                print(f"docs/benchmarks.md:{i + 1}: no 'Measured on:' before it")
            paragraphs = []
        if line.startswith("```"):
            fence = not fence
            continue
        if fence or line.startswith("|"):
            continue
        if not line.strip():
            paragraphs.append("")
        elif paragraphs and paragraphs[-1]:
            paragraphs[-1] += " " + line
        else:
            paragraphs.append(line)
    assert blocks > 15
    assert missing == 0, f"{missing} of {blocks} tables say not where they were measured"
