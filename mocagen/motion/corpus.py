"""Which corpus a motion file belongs to, and its split group (``split.group_by``).

Real corpora repeat a content many times (a CMU subject's trials, Bandai's same action
in 5+ styles); a split by sequence then puts nearly the same motion on both sides. A
group is a set of sequences that must stay on one side. Layouts recognised, by the file
name (so a copy anywhere on disk is grouped the same way):

| corpus | file name | source | subject | content |
|---|---|---|---|---|
| CMU (any conversion) | ``<subject>_<trial>.fbx/.bvh`` (``01_01.fbx``, ``131_03.bvh``) | ``cmu`` | ``cmu:<subject>`` | ``cmu:<subject>`` |
| Bandai-Namco Research Motiondataset | ``dataset-<N>_<content>_<style>_<nnn>.bvh`` | ``bandai`` | ``bandai:dataset-<N>_<content>`` | ``bandai:<content>`` |
| mocagen generated sets | ``synth-<seed>-<index>.bvh`` | ``synth:<seed>`` | the sequence id | the sequence id |
| anything else | the sequence id ``a/b/name.ext`` | ``other:a`` (top folder; ``other`` for ``name.ext``) | ``other:a/b`` (parent folder; the id for ``name.ext``) | the sequence id |

CMU has no content annotation and a subject's trials are one capture session, so
content = subject. Bandai's content comes from its JSON annotation (``{"content": k}``
next to the BVH, labels in ``../cfg/content_label.txt``) when both are readable, else from
the file name; content ignores the style and the dataset number (``walk`` of dataset-1 and
dataset-2 are one content). ``none``: every sequence is its own group.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path, PurePosixPath

from mocagen.files import json_loads

GROUP_MODES = ("none", "source", "subject", "content")
_CMU = re.compile(r"^(\d{1,3})_(\d{1,3})$")
_BANDAI = re.compile(r"^(dataset-\d+)_([a-z0-9-]+)_([a-z0-9-]+)_(\d+)$", re.IGNORECASE)
_SYNTH = re.compile(r"^synth-(\d+)-\d+$")
_MAX_ANNOTATION_BYTES = 1 << 16

log = logging.getLogger(__name__)


def _bandai_content(path: Path, prefix: str, from_name: str) -> str:
    """Content label of a Bandai clip: its JSON annotation, else the name's ``from_name``."""
    try:
        ann = path.with_suffix(".json")
        labels = path.parent.parent / "cfg" / "content_label.txt"
        if not (ann.is_file() and labels.is_file()) or ann.stat().st_size > _MAX_ANNOTATION_BYTES:
            return from_name
        index = json_loads(ann.read_text(encoding="utf-8")).get("content")
        names = labels.read_text(encoding="utf-8").split()
        if isinstance(index, int) and 0 <= index < len(names) and names[index].startswith(prefix + "_"):
            label = names[index][len(prefix) + 1 :]
            if label != from_name:
                log.warning("%s: annotation content %r differs from the file name's %r; using the annotation",
                            ann, label, from_name)  # fmt: skip
            return label
    except (OSError, UnicodeDecodeError, ValueError, AttributeError):
        pass
    return from_name


def sequence_group(mode: str, sequence_id: str, path: str | Path) -> str:
    """The group of one sequence under ``mode`` (one of GROUP_MODES; see the module table)."""
    if mode == "none":
        return sequence_id
    p = Path(path)
    stem = p.stem
    if m := _CMU.match(stem):
        return "cmu" if mode == "source" else f"cmu:{int(m.group(1)):02d}"
    if m := _BANDAI.match(stem):
        if mode == "source":
            return "bandai"
        if mode == "subject":
            return f"bandai:{m.group(1)}_{m.group(2)}"
        return f"bandai:{_bandai_content(p, m.group(1), m.group(2))}"
    if m := _SYNTH.match(stem):
        return f"synth:{int(m.group(1))}" if mode == "source" else sequence_id
    parts = PurePosixPath(sequence_id).parts
    if mode == "source":
        return f"other:{parts[0]}" if len(parts) > 1 else "other"
    if mode == "subject":
        return f"other:{PurePosixPath(sequence_id).parent.as_posix()}" if len(parts) > 1 else sequence_id
    return sequence_id
