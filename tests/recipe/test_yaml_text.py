"""YAML text of recipes and ``--set`` values: a syntax error is one line with LINE:COLUMN
and the parser's problem; a key given twice in one mapping is refused."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mocagen.errors import RecipeError
from mocagen.recipe import load_recipe
from mocagen.recipe.yaml_text import DuplicateKeyError, load_yaml

REPO = Path(__file__).resolve().parents[2]
GOOD = "sources: {motions: builtin:synth, identities: {random: 4}}\n"


def _cli(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "mocagen", "build", "r.yaml", "--dry-run", *args], cwd=tmp_path,
                          capture_output=True, text=True, env=env, timeout=120)


@pytest.mark.parametrize(
    ("text", "line"),
    [
        ("seed: [1,\n", "r.yaml:2:1: not valid YAML (expected the node content, but found '<stream end>')"),
        ("seed: [1, 2\n", "r.yaml:2:1: not valid YAML (expected ',' or ']', but got '<stream end>')"),
        ("name: 'demo\n", "r.yaml:2:1: not valid YAML (found unexpected end of stream)"),
        ("sources:\n\tmotions: x\n", "r.yaml:2:1: not valid YAML (found character '\\t' that cannot start any token)"),
        ("seed: *nope\n", "r.yaml:1:7: not valid YAML (found undefined alias 'nope')"),
        (GOOD + "seed: 1\nname: a\nseed: 2\n",
         "r.yaml:4:1: expected each key once in a mapping, found 'seed' again (first at line 2); remove one of them"),
        ("sources:\n  motions: builtin:synth\n  identities: {random: 4}\n  motions: x.bvh\n",
         "r.yaml:4:3: expected each key once in a mapping, found 'motions' again (first at line 2); remove one of them"),
        (GOOD + "render: {resolution: [64, 64], resolution: [32, 32]}\n",
         "r.yaml:2:32: expected each key once in a mapping, found 'resolution' again (first at line 2); "
         "remove one of them"),
    ],
    ids=["open-list", "unclosed-list", "open-quote", "tab", "undefined-alias", "dup-top", "dup-nested", "dup-flow"],
)
def test_recipe_yaml_error_is_one_line(tmp_path: Path, text: str, line: str) -> None:
    (tmp_path / "r.yaml").write_text(text)
    with pytest.raises(RecipeError) as err:
        load_recipe(tmp_path / "r.yaml")
    assert str(err.value) == f"{tmp_path}/{line}"
    proc = _cli(tmp_path)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr == f"error: {line}\n"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("item", "line"),
    [
        ("seed=[1,", "r.yaml: --set seed: value '[1,' at 1:4 is not valid YAML (expected the node content, "
                     "but found '<stream end>')"),
        ("seed=*a", "r.yaml: --set seed: value '*a' at 1:1 is not valid YAML (found undefined alias 'a')"),
        ("=*a", "r.yaml: --set '=*a': expected KEY=VALUE with a dotted key such as render.resolution, found key ''"),
        ("render.=1", "r.yaml: --set 'render.=1': expected KEY=VALUE with a dotted key such as render.resolution, "
                      "found key 'render.'"),
        ("render={resolution: [64, 64], resolution: [32, 32]}",
         "r.yaml: --set render: value '{resolution: [64, 64], resolution: [32, 32]}' names key 'resolution' twice"),
    ],
)
def test_set_yaml_error_is_one_line(tmp_path: Path, item: str, line: str) -> None:
    (tmp_path / "r.yaml").write_text(GOOD)
    proc = _cli(tmp_path, "--set", item)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr == f"error: {line}\n"


def test_safe_load_semantics_otherwise() -> None:
    import yaml

    text = "base: &b {x: 1, y: [1, 2]}\nother:\n  <<: *b\n  x: 3\nwhen: 2024-01-02\nflag: yes\n"
    assert load_yaml(text) == yaml.safe_load(text)
    assert load_yaml(text)["other"] == {"x": 3, "y": [1, 2]}  # a merged key may be overridden
    assert load_yaml("") is None and load_yaml("[1, {a: 1}]") == [1, {"a": 1}]
    with pytest.raises(yaml.constructor.ConstructorError):
        load_yaml("!!python/object:os.system x")
    with pytest.raises(DuplicateKeyError) as err:
        load_yaml("a: 1\n1: 2\na: 3\n")
    assert err.value.key == "a" and err.value.first_line == 1
