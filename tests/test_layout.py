"""The stage order of ../shared/STYLE.md ("Layout"), checked on every module's imports.

Every ``import mocagen.x`` / ``from mocagen.x import y`` (also the lazy ones inside
functions, and ``import_module("mocagen.x")`` / ``require("mocagen.x")`` calls with a
literal name) is parsed with ``ast`` and must be allowed by ``ALLOWED``: a stage imports
geometry/, the base modules (errors, files, the package root) and the stages whose output
it consumes; only cli/ imports cli/, only cli/ and bench/ import pipeline/ and train/ (a
leaf); report/ (what commands print) sits below both. No module imports a ``_private`` name
(or module) of another package.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "mocagen"

BASE = "base"  # mocagen/__init__.py, errors.py, files.py, images.py: below every stage
TOP = {"cli"}  # the entry point: may import any stage
# stage -> the stages it may import (besides itself and BASE)
ALLOWED: dict[str, set[str]] = {
    BASE: set(),
    "geometry": set(),
    "motion": {"geometry"},
    "body": {"geometry"},
    "retarget": {"geometry", "motion", "body"},
    "sampling": {"geometry", "body"},
    "shards": {"geometry", "body"},
    "recipe": {"geometry", "motion", "retarget", "sampling", "shards"},
    "render": {"geometry", "body", "shards"},  # takes a camera and frames, samples nothing
    "qa": {"geometry", "body", "motion", "render", "shards"},
    "train": {"geometry", "body", "shards", "recipe"},
    "pipeline": {"geometry", "motion", "retarget", "body", "sampling", "render", "shards", "recipe"},
    "report": {"shards"},  # --json output and the dataset summary, for cli/ and bench/
    # benchmarks call the stages they measure as a user would, and print through report/
    "bench": {"geometry", "motion", "body", "render", "shards", "recipe", "pipeline", "train", "report"},
}


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def stage_of(module: str) -> str:
    """'mocagen.render.frames' -> 'render'; the root, errors, files and images -> BASE; __main__ -> cli."""
    parts = module.split(".")
    if len(parts) == 1 or parts[1] in ("errors", "files", "images"):
        return BASE
    return "cli" if parts[1] == "__main__" else parts[1]


def imports_of(path: Path, root: Path) -> list[tuple[int, str, tuple[str, ...]]]:
    """(line, imported mocagen module, names taken from it) of every import in a file."""
    module = module_name(path, root)
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    found: list[tuple[int, str, tuple[str, ...]]] = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            target = ".".join(base + ([node.module] if node.module else []))
            names = tuple(a.name for a in node.names)
            found.append((node.lineno, target, names))
        elif isinstance(node, ast.Import):
            found += [(node.lineno, a.name, ()) for a in node.names]
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)
              and getattr(node.func, "attr", getattr(node.func, "id", None)) in ("import_module", "require")):
            found.append((node.lineno, node.args[0].value, ()))
    return [(line, t, n) for line, t, n in found if t == "mocagen" or t.startswith("mocagen.")]


def layout_violations(root: Path = ROOT) -> list[str]:
    """One line per import against the stage order: 'FILE:LINE: A imports B (...)'."""
    out: list[str] = []
    for path in sorted(root.rglob("*.py")):
        module = module_name(path, root)
        mine = stage_of(module)
        where = f"{path.relative_to(root.parent)}"
        for line, target, names in imports_of(path, root):
            theirs = stage_of(target)
            if theirs != mine and mine not in TOP:
                if mine not in ALLOWED:
                    out.append(f"{where}:{line}: {mine} imports {target} (unknown stage {mine})")
                elif theirs != BASE and theirs not in ALLOWED[mine]:
                    out.append(f"{where}:{line}: {mine} imports {target}; {mine} may import {sorted(ALLOWED[mine]) or 'no stage'}")
            if theirs != mine:
                private = [p for p in target.split(".")[1:] if p.startswith("_") and not p.startswith("__")]
                private += [n for n in names if n.startswith("_") and not n.startswith("__")]
                if private:
                    out.append(f"{where}:{line}: {mine} imports private {', '.join(private)} of {target}")
    return out


def test_mocagen_follows_the_stage_order() -> None:
    found = layout_violations()
    assert found == [], "\n".join(found)
    assert sum(1 for _ in ROOT.rglob("*.py")) > 100  # the walk really saw the package


def test_the_rules_of_style_md() -> None:
    never_import = {"pipeline", "cli", "bench", "train"}
    for stage, allowed in ALLOWED.items():
        if stage != "bench":
            assert not allowed & never_import, stage
    assert "cli" not in ALLOWED["bench"] and TOP == {"cli"}  # bench is checked like any other package
    assert ALLOWED["geometry"] == set()
    assert not ALLOWED["motion"] & {"body", "retarget", "sampling", "render", "shards", "recipe", "qa"}
    assert "sampling" not in ALLOWED["qa"] and "qa" not in ALLOWED["pipeline"]
    assert not ALLOWED["render"] & {"recipe", "sampling"}  # the renderer is handed a camera and frames


def class_homes(root: Path = ROOT) -> dict[str, list[str]]:
    """Class name -> the modules defining a class of that name at top level."""
    homes: dict[str, list[str]] = {}
    for path in sorted(root.rglob("*.py")):
        for node in ast.parse(path.read_text(), str(path)).body:
            if isinstance(node, ast.ClassDef):
                homes.setdefault(node.name, []).append(module_name(path, root))
    return homes


def test_one_class_per_name() -> None:
    twice = {name: where for name, where in class_homes().items() if len(where) > 1}
    assert twice == {}, twice
    assert {"BuildPlan", "RetargetPlan", "SplitSpec", "SplitReader"} <= set(class_homes())


def test_class_names_checker_sees_a_second_class(tmp_path: Path) -> None:
    root = _plant(tmp_path, {"pipeline/plan.py": "class Plan:\n    pass\n", "retarget/plan.py": "class Plan: ...\n"})
    assert class_homes(root)["Plan"] == ["mocagen.pipeline.plan", "mocagen.retarget.plan"]


def _plant(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "mocagen"
    for rel, text in {"__init__.py": "", "errors.py": "", **files}.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        (p.parent / "__init__.py").touch()
        p.write_text(text)
    return root


@pytest.mark.parametrize(
    ("files", "want"),
    [
        ({"geometry/projection.py": "from mocagen.body.skeleton import PARENTS\n"},
         ["mocagen/geometry/projection.py:1: geometry imports mocagen.body.skeleton; geometry may import no stage"]),
        ({"motion/bvh.py": "import numpy\n\ndef f():\n    from mocagen.body import rotations\n"},
         ["mocagen/motion/bvh.py:4: motion imports mocagen.body; motion may import ['geometry']"]),
        ({"render/frames.py": "from ..pipeline.clips import read_clip_npz\n"},
         ["mocagen/render/frames.py:1: render imports mocagen.pipeline.clips; render may import "
          "['body', 'geometry', 'shards']"]),
        ({"render/frames.py": "def f():\n    from mocagen.sampling.camera import sample_camera\n"},
         ["mocagen/render/frames.py:2: render imports mocagen.sampling.camera; render may import "
          "['body', 'geometry', 'shards']"]),
        ({"shards/reader.py": "import mocagen.train.data\n"},
         ["mocagen/shards/reader.py:1: shards imports mocagen.train.data; shards may import ['body', 'geometry']"]),
        ({"recipe/load.py": "import importlib\nm = importlib.import_module('mocagen.report.jsonout')\n"},
         ["mocagen/recipe/load.py:2: recipe imports mocagen.report.jsonout; recipe may import "
          "['geometry', 'motion', 'retarget', 'sampling', 'shards']"]),
        ({"sampling/identities.py": "from mocagen.body.derive import _aligned, build_template\n"},
         ["mocagen/sampling/identities.py:1: sampling imports private _aligned of mocagen.body.derive"]),
        ({"cli/fbx.py": "from mocagen.motion import _ufbx_child\n"},
         ["mocagen/cli/fbx.py:1: cli imports private _ufbx_child of mocagen.motion"]),
        ({"bench/build.py": "def f():\n    from mocagen.cli.inspect import inspect_cmd\n"},
         ["mocagen/bench/build.py:2: bench imports mocagen.cli.inspect; bench may import "
          "['body', 'geometry', 'motion', 'pipeline', 'recipe', 'render', 'report', 'shards', 'train']"]),
        ({"report/summary.py": "from mocagen.pipeline.stages import build\n"},
         ["mocagen/report/summary.py:1: report imports mocagen.pipeline.stages; report may import ['shards']"]),
        ({"extras/x.py": "from mocagen.geometry import rotations\n"},
         ["mocagen/extras/x.py:1: extras imports mocagen.geometry (unknown stage extras)"]),
    ],
)
def test_checker_catches_planted_violations(tmp_path: Path, files: dict[str, str], want: list[str]) -> None:
    assert layout_violations(_plant(tmp_path, files)) == want


def test_checker_accepts_allowed_imports(tmp_path: Path) -> None:
    root = _plant(tmp_path, {
        "motion/bvh.py": "from mocagen.geometry.rotations import euler_to_matrix\nfrom mocagen.errors import X\n",
        "render/frames.py": "from .groundtruth import joint_visibility\nfrom ._private import y\n",
        "cli/build.py": "from mocagen.pipeline import build\nfrom mocagen.cli.train import _overrides\n",
        "pipeline/shard_job.py": "from mocagen.render.frames import prepare_clip\n",
        "__main__.py": "from mocagen.cli import main\n",
        "bench/build.py": "from mocagen.pipeline import build\nfrom mocagen.report.summary import dataset_summary\n",
    })  # fmt: skip
    assert layout_violations(root) == []
