"""The JSON-lines results file of a campaign.

One JSON object per line: a ``{"type": "header", ...}`` record each time a campaign
starts or resumes (package version, time, executor and the config as read), then one
``{"type": "trial", ...}`` record per finished trial, appended and flushed to disk the
moment the trial ends. A crash can leave at most a partial last line; :meth:`ResultStore.open`
cuts it off before appending, and :func:`read_records` skips it.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import IO, Any

import stlfalsify

#: The results file inside a campaign's output folder.
RESULTS_FILE = "results.jsonl"


def read_records(path: str | Path) -> list[dict[str, Any]]:
    """Every record of the JSON-lines file ``path``, in order.

    A line that is not a JSON object (a write cut short by a crash) is skipped with a
    warning.
    """
    records = []
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                record = None
            if not isinstance(record, dict):
                warnings.warn(f"{path}:{number}: skipped a line that is not a record", stacklevel=2)
                continue
            records.append(record)
    return records


def latest_trials(records: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Trial records by key; where a key repeats (a retried trial) the last one wins."""
    return {r["key"]: r for r in records if r.get("type") == "trial"}


class ResultStore:
    """Append-only access to a campaign's results file."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file: IO[str] | None = None

    def finished(self) -> dict[str, dict[str, Any]]:
        """The stored trial records by key (empty when the file does not exist yet)."""
        if not self.path.exists():
            return {}
        return latest_trials(read_records(self.path))

    def open(self, config_source: Mapping[str, Any], executor: str) -> None:
        """Open for appending and write a header record."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        _cut_partial_line(self.path)
        self._file = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()
        self.append(
            {
                "type": "header",
                "version": stlfalsify.__version__,
                "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                "executor": executor,
                "config": dict(config_source),
            }
        )

    def append(self, record: Mapping[str, Any]) -> None:
        """Write ``record`` as one line and push it to disk."""
        if self._file is None:
            raise RuntimeError("ResultStore.append before open()")
        self._file.write(json.dumps(record, default=str) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None


def _cut_partial_line(path: Path) -> None:
    """Drop a last line without its newline (a write cut short), so appends start clean."""
    if not path.exists() or path.stat().st_size == 0:
        return
    with open(path, "rb+") as f:
        data = f.read()
        if data.endswith(b"\n"):
            return
        f.truncate(data.rfind(b"\n") + 1)
