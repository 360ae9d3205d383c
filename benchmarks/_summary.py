"""What every benchmark shares: writing its summary for ``--json PATH``."""

from __future__ import annotations

import json
from pathlib import Path


def write_summary(path: str | None, summary: dict) -> None:
    """Write ``summary`` as JSON to ``path`` (creating its folder); nothing when ``path`` is None."""
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(summary, indent=2))
