"""One outcome of a validation check (``mocagen validate``): what both the dataset checks
(``qa.checks``) and the ground-truth checks (``qa.gtchecks``) return."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Finding:
    """check: its name; ok: passed; detail: one line for the report; skipped: not run."""

    check: str
    ok: bool
    detail: str
    skipped: bool = False

    def line(self) -> str:
        tag = "skip" if self.skipped else ("ok  " if self.ok else "FAIL")
        return f"{tag} {self.check}: {self.detail}"
