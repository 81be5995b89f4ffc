"""The report's sections of a recording (filled in below)."""

from __future__ import annotations

from pathlib import Path


def sections(out_dir: Path, report_dir: Path) -> list[str]:
    return []
