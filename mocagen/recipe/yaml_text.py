"""YAML text of recipes and ``--set`` values: ``yaml.safe_load`` semantics, except that a
key given twice in one mapping is refused (YAML itself keeps the last silently), and
errors described in one line (``LINE:COLUMN: problem``), never YAML's multi-line
snippet with a caret."""

from __future__ import annotations

from typing import Any

import yaml

from mocagen.errors import first_line

_MERGE_TAG = "tag:yaml.org,2002:merge"


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping names one key twice; ``key`` and ``first_line`` (1-based) of its first use."""

    def __init__(self, key: Any, first: yaml.Node, again: yaml.Node) -> None:
        self.key = key
        self.first_line = first.start_mark.line + 1
        super().__init__(None, None, f"found key {key!r} again (first at line {self.first_line})", again.start_mark)


class RecipeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that raises DuplicateKeyError for a key given twice in a mapping.
    Keys merged in with ``<<: *anchor`` may be overridden, as YAML intends."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, yaml.Node] = {}
        for key_node, _ in node.value:
            if key_node.tag == _MERGE_TAG:
                continue
            key = self.construct_object(key_node, deep=deep)
            try:
                first = seen.setdefault(key, key_node)
            except TypeError:
                continue  # an unhashable key: SafeLoader's own error follows
            if first is not key_node:
                raise DuplicateKeyError(key, first, key_node)
        return super().construct_mapping(node, deep)


def load_yaml(text: str) -> Any:
    """``yaml.safe_load(text)`` that refuses duplicate keys (RecipeLoader)."""
    return yaml.load(text, Loader=RecipeLoader)


def yaml_problem(exc: yaml.YAMLError) -> tuple[str, str]:
    """(``LINE:COLUMN``, 1-based, or "" when YAML names no place; the problem in one line)."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    where = f"{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
    problem = getattr(exc, "problem", None) or getattr(exc, "context", None)
    return where, " ".join(str(problem).split()) if problem else first_line(exc)
