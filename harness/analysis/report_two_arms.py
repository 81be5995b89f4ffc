"""Two-arm report (in progress)."""

from __future__ import annotations

import json
from typing import Any


def summary_table(summary: dict[str, Any]) -> str:
    return json.dumps(summary["variants"], indent=1)[:3000]
