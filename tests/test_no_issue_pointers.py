"""Tracked files say what they mean instead of pointing at this project's issue tracker.

A reader of a clone cannot open the tracker, so "issue 12" or "(issue 15)" tells them nothing, and
neither does a pointer to a planning file that is not in the repository (SPEC.md, REFERENCES.md).
Citations of another project's public issues (e.g. "habitat-lab issue 345") are allowed.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

SUFFIXES = {".md", ".py", ".sh", ".toml", ".txt"}
NAMES = {"Makefile"}

# "issue 12", "Issues 12", "issue #12", and the hyphenated "issue-12" of compound adjectives.
ISSUE_POINTER = re.compile(r"\b[Ii]ssues?[ -]#?\d+")

# External projects whose public issues are cited: the project's name right before the match.
EXTERNAL_PREFIXES = ("habitat-lab ",)

MISSING_FILES = ("SPEC.md", "REFERENCES.md")


def _tracked_text_files() -> list[tuple[str, str]]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("git or the .git directory is not available")
    result = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=False)
    if result.returncode != 0:
        pytest.skip(f"git ls-files failed: {result.stderr.decode(errors='replace').strip()}")
    files = []
    for rel in result.stdout.decode().split("\0"):
        if not rel or rel.startswith("tests/"):
            continue
        path = ROOT / rel
        if path.suffix not in SUFFIXES and path.name not in NAMES:
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue
        files.append((rel, text))
    return files


def _offenders(rel: str, text: str) -> list[str]:
    found = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        for match in ISSUE_POINTER.finditer(line):
            before = line[: match.start()]
            if before.endswith(EXTERNAL_PREFIXES):
                continue
            found.append(f"{rel}:{lineno}: {match.group(0)!r}")
        for name in MISSING_FILES:
            if name in line:
                found.append(f"{rel}:{lineno}: {name!r}")
    return found


def test_no_issue_tracker_or_missing_file_pointers():
    offenders = [o for rel, text in _tracked_text_files() for o in _offenders(rel, text)]
    assert not offenders, (
        "tracked files point at the issue tracker or at files not in the repository; say what is meant, "
        "a clone's reader cannot open the issue tracker:\n  " + "\n  ".join(offenders)
    )


def test_external_citations_allowed():
    assert _offenders("x.md", "View points (habitat-lab issue 345) are") == []
    assert _offenders("x.md", "the study of issue 12 and (Issue 17)") == [
        "x.md:1: 'issue 12'",
        "x.md:1: 'Issue 17'",
    ]
    assert _offenders("x.md", "the issue-12 settings, see SPEC.md") == [
        "x.md:1: 'issue-12'",
        "x.md:1: 'SPEC.md'",
    ]
