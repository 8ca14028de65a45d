"""What the benchmark scripts share: the time-and-load stamp of a result, and writing it out."""

from __future__ import annotations

import datetime as _dt
import json
import os
from pathlib import Path


def stamp() -> dict:
    """The date (local, ISO) and the load average when a measurement ends."""
    return {"date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
            "loadavg": [round(x, 2) for x in os.getloadavg()]}


def publish(data: dict, report: str, json_path: Path | None) -> dict:
    """Print the Markdown report and write the results as JSON (when a path is given)."""
    print(report)
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(data, indent=2) + "\n")
    return data
