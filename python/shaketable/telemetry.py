"""Reader for the controller's telemetry files (pure Python + NumPy).

``<stem>.npy`` is a NumPy structured array, one record per control cycle (every field 8
bytes, documented in docs/runtime.md); ``<stem>.json`` beside it carries the software
version, the SHA-256 of the table, deployment and profile files, the field table, the state
and cause names, and the record and drop counts.

    >>> from shaketable import telemetry
    >>> run = telemetry.load("telemetry/simulate.npy")
    >>> run.records["len"][:, 0]          # S1 length, m
    >>> run.state_names()[-1], run.meta["cause"]
    >>> df = run.to_pandas()              # vector fields flattened: len_0 … len_5
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Telemetry", "load"]


@dataclass
class Telemetry:
    """One run: ``records`` (structured array) and ``meta`` (the ``.json`` sidecar)."""

    records: np.ndarray
    meta: dict[str, Any]

    def state_names(self) -> list[str]:
        """Lifecycle state name of every record."""
        names = self.meta.get("states", [])
        return [names[s] if s < len(names) else str(s) for s in self.records["state"]]

    def cause_name(self, code: int) -> str:
        """Name of a cause code (0 = none)."""
        for c in self.meta.get("causes", []):
            if c["code"] == code:
                return c["name"]
        return "none" if code == 0 else str(code)

    def to_pandas(self):
        """A pandas DataFrame, vector fields flattened to ``name_i`` columns."""
        import pandas as pd

        cols: dict[str, np.ndarray] = {}
        for name in self.records.dtype.names:
            v = self.records[name]
            if v.ndim == 1:
                cols[name] = v
            else:
                for i in range(v.shape[1]):
                    cols[f"{name}_{i}"] = v[:, i]
        return pd.DataFrame(cols)


def load(path: str | Path) -> Telemetry:
    """Reads ``<stem>.npy`` and its ``<stem>.json``.

    A file whose writer did not finish (header count 0) is read from its size instead.
    """
    p = Path(path)
    if p.suffix != ".npy":
        p = p.with_suffix(".npy")
    meta_path = p.with_suffix(".json")
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    arr = np.load(p, allow_pickle=False)
    if arr.shape[0] == 0 and p.stat().st_size > 0:
        with open(p, "rb") as f:
            version = np.lib.format.read_magic(f)
            # Public readers only (the private `_read_array_header` moved in NumPy 2).
            if version == (1, 0):
                _, _, dtype = np.lib.format.read_array_header_1_0(f)
            else:
                _, _, dtype = np.lib.format.read_array_header_2_0(f)
            offset = f.tell()
        n = (p.stat().st_size - offset) // dtype.itemsize
        arr = np.memmap(p, dtype=dtype, mode="r", offset=offset, shape=(n,))
    return Telemetry(records=np.asarray(arr), meta=meta)
