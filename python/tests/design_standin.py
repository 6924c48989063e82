"""A pure-Python stand-in for the Rust ``shaketable.Study`` (same signatures), used by the
runner's tests until the kernel lands; never shipped. Its metrics are analytic functions of
the parameter vector, its tables are the reference table."""

from __future__ import annotations

import os
import time
import tomllib
from pathlib import Path

import numpy as np

REFERENCE = Path(__file__).resolve().parents[2] / "configs" / "reference-table.toml"
AXES = ("x", "y", "z", "roll", "pitch", "yaw")


class Study:
    def __init__(self, doc: dict) -> None:
        self._doc = doc
        p = doc["parameter"]
        self.names = [q["name"] for q in p]
        self.lower = np.array([q["lower"] for q in p], dtype=np.float64)
        self.upper = np.array([q["upper"] for q in p], dtype=np.float64)
        self.search = dict(doc["search"])
        self.robustness = doc.get("robustness")
        self.objectives = list(doc["objectives"])
        self.constraints = [(c["name"], c["op"], float(c["value"])) for c in doc.get("constraint", [])]

    @staticmethod
    def from_toml(path) -> "Study":
        return Study.from_toml_str(Path(path).read_text())

    @staticmethod
    def from_toml_str(text: str) -> "Study":
        return Study(tomllib.loads(text))

    def table_toml(self, x) -> str:
        return REFERENCE.read_text()

    def evaluate(self, X, threads=None) -> dict:
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        time.sleep(float(os.environ.get("SHAKETABLE_DESIGN_DELAY", "0")) * len(X))
        u = (X - self.lower) / (self.upper - self.lower)
        valid = u[:, 0] < 0.9
        out: dict = {"valid": valid, "reason": ["" if v else "collision:S1-T2" for v in valid]}
        for i, a in enumerate(AXES):
            out[f"reach_{a}_min"] = -0.1 - 0.01 * i - 0.05 * u[:, i % u.shape[1]]
            out[f"reach_{a}_max"] = 0.1 + 0.01 * i + 0.05 * u[:, (i + 1) % u.shape[1]]
        out["box_scale"] = 0.5 + u.mean(1)
        out["box_feasible"] = out["box_scale"] >= 1.0
        out["worst_lambda"] = 3.0 + 4.0 * (u[:, 1] - 0.3) ** 2 + u[:, 0]
        out["peak_force"] = 5e4 * (1.5 - u[:, 0]) + 1e4 * u[:, 1]
        out["peak_flow"] = 1e-3 * (1 + u[:, 1])
        out["footprint"] = 4.0 + 2.0 * u.sum(1)
        out["height"] = 1.0 + 0.1 * u[:, -1]
        for k in out:
            if k not in ("valid", "reason", "box_feasible"):
                out[k] = np.where(valid, out[k], np.nan)
        return out

    def evaluate_reference(self) -> dict:
        return self.evaluate(0.5 * (self.lower + self.upper)[None, :])
