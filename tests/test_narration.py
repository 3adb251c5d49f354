"""The code, the tests and the docs speak of the product, not of how it was made.

Every Python file under mocagen/ and tests/, README.md and every file under docs/ are
read for narration: issue numbers, the current work session, a commit hash named as one,
"before/after this change" (the rules below); in Python comments and docstrings
also "session" in the sense of a work session and bare commit-like hashes (7-40 hex
digits, letters and digits mixed, standing alone). A version that matters is named by
the format's ``*_VERSION`` constant instead. Each finding is one ``FILE:LINE: rule: text``.
"""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# anywhere: comments, docstrings, error texts, any other string, Markdown
EVERYWHERE = {
    "issue number": re.compile(r"\bissues? #?\d+", re.IGNORECASE),
    "current session": re.compile(r"\bthis\s+session\b", re.IGNORECASE),
    "commit hash": re.compile(r"\bcommits? [0-9a-f]{7,40}\b", re.IGNORECASE),
    "this change": re.compile(r"\b(before|after|since) this change\b", re.IGNORECASE),
}
# a work session: "session" that is not a motion-capture session (a subject's trials), a
# process session (setsid) or pytest's fixture scope
SESSION = re.compile(r"\bsessions?\b", re.IGNORECASE)
SESSION_OK = re.compile(r"(capture|trials?|process|login|terminal|new)\b[^.;]{0,40}$", re.IGNORECASE)
# a hash standing alone: not part of a file name, a path, an id (``resnet50-0676ba61.pth``,
# ``ID@sha256:0123456789ab``) or a longer word
BARE_HEX = re.compile(r"(?<![\w.:/@-])(?=[0-9a-f]*[0-9])(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}(?![\w.:/@-])")


def _work_session(text: str) -> bool:
    return any(not SESSION_OK.search(text[: m.start()]) for m in SESSION.finditer(text))


def _prose_of_python(text: str) -> list[tuple[int, str, bool]]:
    """(line, text, is prose) of every comment and string literal: prose = a comment or a
    triple-quoted string (docstrings); other strings are error texts and data."""
    out: list[tuple[int, str, bool]] = []
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type == tokenize.COMMENT:
            out.append((tok.start[0], tok.string, True))
        elif tok.type == tokenize.STRING or tok.type == getattr(tokenize, "FSTRING_MIDDLE", -1):
            body = tok.string.lstrip("rRbBuUfF")
            out.append((tok.start[0], tok.string, body.startswith(('"""', "'''"))))
    return out


def _prose_of_markdown(text: str) -> list[tuple[int, str, bool]]:
    """(line, text, is prose) per line; fenced code blocks and inline code are not prose."""
    out, fenced = [], False
    for n, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        out.append((n, line, not fenced))
    return out


def narration(paths: list[Path], root: Path = ROOT) -> list[str]:
    """One ``FILE:LINE: rule: text`` per narrating line of ``paths``."""
    found: list[str] = []
    for path in paths:
        text = path.read_text(encoding="utf-8")
        pieces = _prose_of_python(text) if path.suffix == ".py" else _prose_of_markdown(text)
        for start, piece, prose in pieces:
            for offset, line in enumerate(piece.splitlines() or [""]):
                where = f"{path.relative_to(root)}:{start + offset}"
                rules = [name for name, rx in EVERYWHERE.items() if rx.search(line)]
                if prose:
                    plain = re.sub(r"`[^`]*`", "", line) if path.suffix == ".md" else line
                    if _work_session(plain):
                        rules.append("session")
                    if path.suffix == ".py" and BARE_HEX.search(line):
                        rules.append("commit-like hash")
                found += [f"{where}: {rule}: {line.strip()[:120]}" for rule in rules]
    return found


def project_files(root: Path = ROOT) -> list[Path]:
    files = sorted((root / "mocagen").rglob("*.py")) + sorted((root / "tests").rglob("*.py"))
    files += [root / "README.md"] if (root / "README.md").is_file() else []
    files += sorted(p for p in (root / "docs").rglob("*.md")) if (root / "docs").is_dir() else []
    return files


def test_code_and_tests_do_not_narrate() -> None:
    here = Path(__file__).resolve()  # this file quotes narration to plant it
    files = [p for p in project_files() if p.suffix == ".py" and p != here]
    assert len(files) > 200  # the walk really saw mocagen/ and tests/
    found = narration(files)
    assert found == [], "\n".join(found)


def test_readme_and_docs_do_not_narrate() -> None:
    files = [p for p in project_files() if p.suffix == ".md"]
    assert files, "README.md"
    found = narration(files)
    assert found == [], "\n".join(found)


# the planted texts are joined from parts, so that a plain grep of the tree finds no narration
ISSUE, SESSION_WORD = "iss" + "ue", "sess" + "ion"


@pytest.mark.parametrize(
    ("name", "text", "want"),
    [
        ("mocagen/shards/x.py", 'raise ShardError(f"{p}: written by builds since ' + ISSUE + ' 12")\n',
         ["mocagen/shards/x.py:1: issue number"]),
        ("tests/test_x.py", '"""Checks the reader.\n\nFixed in this ' + SESSION_WORD + '."""\n',
         ["tests/test_x.py:3: current session", "tests/test_x.py:3: session"]),
        ("tests/test_y.py", "x = 1  # the speed-up of commit 39cced7\n",
         ["tests/test_y.py:1: commit hash", "tests/test_y.py:1: commit-like hash"]),
        ("mocagen/z.py", "# as before this change; see 84b29b3\n",
         ["mocagen/z.py:1: this change", "mocagen/z.py:1: commit-like hash"]),
        ("docs/results.md", "Measured in the second session.\n\n```\nsee " + ISSUE + " 3\n```\n`a session`\n",
         ["docs/results.md:1: session", "docs/results.md:4: issue number"]),
        ("README.md", "| CMU | `cmu:<subject>` (a subject's trials are one session) |\n", []),
        ("tests/conftest.py", '@pytest.fixture(scope="session")\ndef f():\n    """Read once per test run."""\n', []),
        ("tests/test_z.py", '"""A sha256 (``ID@sha256:0123456789ab``), resnet50-0676ba61.pth, a capture session."""\n', []),
        ("mocagen/q.py", 'PINS = {"iuv": "0190d5bd4ef835af"}  # content hashes are data, not prose\n', []),
    ],
)
def test_finds_planted_narration(tmp_path: Path, name: str, text: str, want: list[str]) -> None:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    found = narration([path], tmp_path)
    assert [": ".join(f.split(": ", 2)[:2]) for f in found] == want, found
