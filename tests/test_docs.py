"""The docs (README.md and docs/*.md) agree with the code they describe.

- Every command and sub-command of the ``mocagen`` click group is named in them.
- Every ``mocagen ...`` command line they show (in fenced code blocks and in inline code)
  parses: its sub-command path exists, ``--help`` on that path exits 0, and every
  ``--option`` shown is an option of that command.
- Every relative link points at a file that exists, and at a heading of it that exists.
- Every ``*_VERSION`` format constant has a row per version in docs/shards.md's table.
- The README's quickstart is the test command CI runs, its minimal recipe loads, its
  picture is a small PNG; the docs speak of the product, not of how it was made.
"""

from __future__ import annotations

import ast
import re
import shlex
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from mocagen.cli import cli

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = [README, *sorted((ROOT / "docs").glob("*.md"))]
DOC_NAMES = ("template", "motion", "retarget", "render", "recipes", "shards", "building", "training",
             "predict", "results")

FENCE = re.compile(r"^ {0,3}```[^\n]*\n(.*?)^ {0,3}```[ \t]*$", re.M | re.S)
INLINE = re.compile(r"(?<!`)`([^`]+)`(?!`)")
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
# leading words of a shell line before the program: VAR=value, nice -n N, timeout N, python -m
PREFIX = re.compile(r"^([A-Z_][A-Z0-9_]*=\S*|nice|-n|-?\d+|timeout|time|/usr/bin/time|python3?|\S*/python3?|-m)$")


def command_tree(group: click.Group = cli) -> dict[tuple[str, ...], click.Command]:
    """Every command path of the CLI, groups included: () is ``mocagen`` itself."""
    out: dict[tuple[str, ...], click.Command] = {(): group}

    def walk(cmd: click.Command, path: tuple[str, ...], ctx: click.Context) -> None:
        if isinstance(cmd, click.Group):
            sub_ctx = click.Context(cmd, info_name=path[-1] if path else "mocagen", parent=ctx)
            for name in cmd.list_commands(sub_ctx):
                sub = cmd.get_command(sub_ctx, name)
                assert sub is not None, (path, name)
                out[(*path, name)] = sub
                walk(sub, (*path, name), sub_ctx)

    walk(group, (), click.Context(group, info_name="mocagen"))
    return out


def _options(cmd: click.Command) -> set[str]:
    names = {"--help"}
    for p in cmd.params:
        if isinstance(p, click.Option):
            names.update(p.opts + p.secondary_opts)
    return names


def command_lines(text: str) -> list[str]:
    """The ``mocagen ...`` command lines shown in a markdown text: every line of a fenced code
    block (continuations joined) and every inline code span that runs ``mocagen``."""
    lines: list[str] = []
    for block in FENCE.findall(text):
        lines += [ln for ln in block.replace("\\\n", " ").splitlines() if _program_tokens(ln) is not None]
    prose = FENCE.sub("", text)
    lines += [span for span in (s.replace("\n", " ") for s in INLINE.findall(prose)) if _program_tokens(span) is not None]
    return lines


def _program_tokens(line: str) -> list[str] | None:
    """The tokens of ``line`` from its ``mocagen`` program on, or None when it runs no mocagen."""
    words = line.split()
    i = 0
    while i < len(words) and PREFIX.match(words[i]):
        i += 1
    if i == len(words) or not (words[i] == "mocagen" or words[i].endswith("/mocagen")):
        return None
    return words[i:]


def check_command_line(line: str, tree: dict[tuple[str, ...], click.Command] | None = None) -> list[str]:
    """What is wrong with one shown command line: an unknown sub-command, an option the command
    does not have, a path whose ``--help`` fails. Empty when it parses. Brackets of optional
    parts (``[--json]``) are read as if absent; positional words are not checked."""
    tree = command_tree() if tree is None else tree
    try:
        tokens = shlex.split(line, comments=True)
    except ValueError as exc:
        return [f"does not split as a shell line ({exc})"]
    start = next(i for i, t in enumerate(tokens) if t == "mocagen" or t.endswith("/mocagen"))
    path: tuple[str, ...] = ()
    problems: list[str] = []
    for tok in (t.strip("[]") for t in tokens[start + 1:]):
        cmd = tree[path]
        name = tok.split("=")[0]
        if re.fullmatch(r"--[a-z][\w-]*|-[a-zA-Z]", name):
            if name not in _options(cmd):
                problems.append(f"'{' '.join(('mocagen', *path))}' has no option {name!r}")
        elif isinstance(cmd, click.Group) and not tok.startswith("-"):
            if (*path, tok) not in tree:
                return [*problems, f"unknown command '{' '.join(('mocagen', *path, tok))}'"]
            path = (*path, tok)
    result = CliRunner().invoke(cli, [*path, "--help"])
    if result.exit_code != 0:
        problems.append(f"'{' '.join(('mocagen', *path, '--help'))}' exits {result.exit_code}: {result.output[-300:]}")
    return problems


def slug(heading: str) -> str:
    """GitHub's anchor of a markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    text = FENCE.sub("", path.read_text())
    return {slug(m) for m in re.findall(r"^#{1,6} +(.+?) *#*$", text, re.M)}


@pytest.fixture(autouse=True)
def _quiet_cli(monkeypatch: pytest.MonkeyPatch) -> None:
    """The group callback would silence warnings process-wide; the docs check needs none of it."""
    monkeypatch.setattr("mocagen.cli.quiet_third_parties", lambda: None)


def test_every_doc_file_exists_and_the_readme_is_short() -> None:
    assert [p.stem for p in DOCS[1:]] == sorted(DOC_NAMES)
    assert len(README.read_text().splitlines()) <= 400


def test_every_command_is_named_in_the_docs() -> None:
    text = re.sub(r"\s+", " ", " ".join(p.read_text() for p in DOCS))
    tree = command_tree()
    assert len(tree) >= 30  # mocagen, 13 commands, 5 groups' sub-commands
    missing = [" ".join(("mocagen", *path)) for path in tree if path and f"mocagen {' '.join(path)}" not in text]
    assert not missing, f"commands the docs never name: {missing}"
    table = README.read_text().split("## Commands", 1)[1].split("\n## ", 1)[0]
    rows = [f"mocagen {' '.join(p)}" for p in tree if p and not isinstance(tree[p], click.Group)]
    unlisted = [r for r in rows if f"| `{r}" not in table]
    assert not unlisted, f"commands missing from the README's command table: {unlisted}"


def test_every_shown_command_line_parses() -> None:
    tree = command_tree()
    shown = {(p.name, line) for p in DOCS for line in command_lines(p.read_text())}
    assert len(shown) > 100
    problems = [f"{name}: {problem}" for name, line in sorted(shown) for problem in check_command_line(line, tree)]
    assert not problems, "\n".join(problems)


def test_the_check_fails_on_made_up_commands_and_options() -> None:
    text = """
```bash
mocagen frobnicate out/demo                 # no such command
mocagen motions frob x.bvh                  # no such sub-command
mocagen build recipes/demo.yaml --no-such-option 3
mocagen --verbose inspect out/demo
mocagen build recipes/demo.yaml --dry-run --set seed=3 \\
    --workers 2                              # fine
```
and inline `mocagen validate out/demo --sample 8 --quick`, `mocagen.shards` and `nice -n 5 mocagen motions check --map x`.
"""
    lines = command_lines(text)
    assert len(lines) == 7, lines
    found = {line.split()[1] if line.startswith("mocagen") else "nice": check_command_line(line) for line in lines}
    assert found == {
        "frobnicate": ["unknown command 'mocagen frobnicate'"],
        "motions": ["unknown command 'mocagen motions frob'"],
        "build": [],  # the last of the two build lines: --dry-run, --set and --workers exist
        "--verbose": ["'mocagen' has no option '--verbose'"],
        "validate": ["'mocagen validate' has no option '--quick'"],
        "nice": [],
    }
    bad_build = next(line for line in lines if "--no-such-option" in line)
    assert check_command_line(bad_build) == ["'mocagen build' has no option '--no-such-option'"]


def test_the_coverage_check_sees_a_missing_command() -> None:
    tree = command_tree()
    text = "mocagen build RECIPE, mocagen bench render"
    named = {p for p in tree if p and f"mocagen {' '.join(p)}" in text}
    assert named == {("build",), ("bench",), ("bench", "render")}


def test_relative_links_reach_files_and_headings() -> None:
    bad = []
    for doc in DOCS:
        for target in LINK.findall(FENCE.sub("", doc.read_text())):
            if re.match(r"[a-z]+:", target):
                continue
            file, _, frag = target.partition("#")
            dest = (doc.parent / file).resolve() if file else doc
            if not dest.exists():
                bad.append(f"{doc.name}: {target}: no file {dest}")
            elif frag and frag not in anchors(dest):
                bad.append(f"{doc.name}: {target}: no heading '#{frag}' in {dest.name}")
    assert not bad, "\n".join(bad)
    assert slug("Check table (`mocagen motions check`, `mocagen/retarget/check.py`)") == \
        "check-table-mocagen-motions-check-mocagenretargetcheckpy"


def _version_constants() -> dict[str, int]:
    """Every module-level ``*_VERSION = literal`` of mocagen (GL enums aside): name -> value."""
    out: dict[str, int] = {}
    for path in sorted((ROOT / "mocagen").rglob("*.py")):
        for node in ast.parse(path.read_text()).body:
            if (isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name)
                    and re.fullmatch(r"[A-Z][A-Z0-9_]*_VERSION", node.targets[0].id)
                    and not re.match(r"(EGL|OSMESA|GL)_", node.targets[0].id) and isinstance(node.value, ast.Constant)):
                assert node.targets[0].id not in out, f"two constants named {node.targets[0].id}"
                out[node.targets[0].id] = int(node.value.value)
    return out


def test_every_format_version_has_a_changelog_row() -> None:
    text = (ROOT / "docs" / "shards.md").read_text().split("\n## Versions\n", 1)[1]
    rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in text.splitlines()
            if line.startswith("| `")]
    table: dict[str, set[int]] = {}
    for name, _where, version, what in rows:
        assert what, name
        table.setdefault(name.strip("`"), set()).add(int(version))
    constants = _version_constants()
    assert {"SCHEMA_VERSION", "TRANSFER_VERSION", "READER_VERSION", "ATLAS_VERSION"} <= set(constants)
    assert table == {name: set(range(1, v + 1)) for name, v in constants.items()}


def test_the_quickstart_is_what_ci_runs() -> None:
    text = README.read_text()
    quick = text.split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    assert "make demo" in quick and "make test    # runs the test suite: .venv/bin/python -m pytest -q tests" in quick
    make = (ROOT / "Makefile").read_text()
    assert re.search(r"^VENV \?= \.venv$", make, re.M) and re.search(r"^BIN := \$\(VENV\)/bin$", make, re.M)
    assert re.search(r"^test: setup\n\t\$\(BIN\)/python -m pytest -q tests$", make, re.M)
    assert re.search(r"^demo: setup\n\t\$\(BIN\)/mocagen build recipes/demo\.yaml$", make, re.M)
    run = [ln for ln in (ROOT / ".ci" / "run").read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    assert run[-1] == "make test"


def test_the_minimal_recipe_loads(tmp_path: Path) -> None:
    from mocagen.recipe import load_recipe

    section = README.read_text().split("## A minimal recipe", 1)[1].split("\n## ", 1)[0]
    (yaml_text,) = re.findall(r"```yaml\n(.*?)```", section, re.S)
    path = tmp_path / "mine.yaml"
    path.write_text(yaml_text)
    r = load_recipe(path)
    assert r.sources.motions == ("builtin:synth",) and r.sources.identities.sample == 16
    assert r.sampling.shapes_per_sequence == 4 and r.split.train_fraction == 0.75
    assert r.render.resolution == (224, 224) and r.render.channels == ("iuv", "depth")
    assert "mocagen build mine.yaml --dry-run" in section


def test_the_readme_pictures_are_small_pngs() -> None:
    srcs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README.read_text())
    assert srcs == ["docs/img/preview.png", "docs/img/motion-stats.png"]
    for src in srcs:
        data = (ROOT / src).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and 50_000 < len(data) < 300_000, src


def test_the_docs_speak_of_the_product() -> None:
    narration = re.compile(r"\bissue [0-9]+|\bthis\ssession\b|\bthe issue'?s?\b|\bcommit [0-9a-f]{7,}\b", re.I)
    found = [f"{p.name}:{n}: {line.strip()}" for p in DOCS for n, line in enumerate(p.read_text().splitlines(), 1)
             if narration.search(line)]
    assert not found, "\n".join(found)
