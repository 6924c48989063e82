"""The real ``shaketable.Study`` with a delay per candidate (``SHAKETABLE_DESIGN_DELAY``
seconds), so the resume test can kill a run between two chunks; tests only."""

from __future__ import annotations

import os
import time
from typing import Any

import shaketable as st


class Study:
    def __init__(self, inner: Any) -> None:
        self._inner = inner

    @staticmethod
    def from_toml(path: Any) -> "Study":
        return Study(st.Study.from_toml(path))

    @staticmethod
    def from_toml_str(text: str) -> "Study":
        return Study(st.Study.from_toml_str(text))

    def evaluate(self, X: Any, threads: Any = None) -> dict:
        time.sleep(float(os.environ.get("SHAKETABLE_DESIGN_DELAY", "0")) * len(X))
        return self._inner.evaluate(X, threads=threads)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)
