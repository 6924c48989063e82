"""The replication report's figures recomputed from its own time histories with scipy: the
5 %-damped maximax response spectra by `scipy.signal.lsim` of the continuous oscillator (an
implementation nobody here wrote; the Rust side is Smallwood's recursive filter), and the
in-band, full-band and out-of-band errors by plain numpy over the whole record window."""

from __future__ import annotations

import csv
import subprocess
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from cli import ROOT, shaketable_binary

DOFS = ["x", "y", "z", "roll", "pitch", "yaw"]
ZETA = 0.05


@pytest.fixture(scope="module")
def replication(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`shaketable report test` of the shipped replication on the rated payload."""
    out = tmp_path_factory.mktemp("report")
    subprocess.run(
        [
            str(shaketable_binary()),
            "report",
            "test",
            "--spec",
            str(ROOT / "configs/tests/replicate-6dof.toml"),
            "--payload",
            "rated",
            "--out",
            str(out),
            "--doc",
            str(out / "summary.md"),
        ],
        cwd=ROOT,
        check=True,
        capture_output=True,
    )
    return out / "replicate-6dof"


def _table(path: Path) -> dict[str, np.ndarray]:
    with path.open() as f:
        rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    head, body = rows[0], np.array(rows[1:], dtype=float)
    return {h: body[:, i] for i, h in enumerate(head)}


def _srs_scipy(x: np.ndarray, fs: float, f: float) -> float:
    """Peak absolute acceleration of a base-excited oscillator at `f` Hz, from rest."""
    w = 2.0 * np.pi * f
    sys = scipy.signal.lti([2.0 * ZETA * w, w * w], [1.0, 2.0 * ZETA * w, w * w])
    t = np.arange(x.size) / fs
    _, y, _ = scipy.signal.lsim(sys, x, t, interp=True)
    return float(np.max(np.abs(y)))


def test_response_spectra_match_scipy_lsim_to_1e_3(replication: Path) -> None:
    ts = _table(replication / "replication-time.csv")
    srs = _table(replication / "replication-srs.csv")
    fs = 1.0 / (ts["time_s"][1] - ts["time_s"][0])
    worst = 0.0
    for d in DOFS:
        for k, f in enumerate(srs["frequency_hz"]):
            for ours, signal in (
                (srs[f"reference_{d}"][k], ts[f"reference_{d}"]),
                (srs[f"response_{d}"][k], ts[f"response_full_{d}"]),
            ):
                theirs = _srs_scipy(signal, fs, f)
                rel = abs(ours - theirs) / theirs
                worst = max(worst, rel)
                assert rel < 1e-3, f"{d} at {f:.2f} Hz: {ours} vs scipy {theirs}"
    print(f"SRS: largest relative difference to scipy.signal.lsim {worst:.2e}")


def test_errors_over_the_whole_window_match_numpy(replication: Path) -> None:
    ts = _table(replication / "replication-time.csv")
    it = _table(replication / "replication-error.csv")
    last = -1
    for d in DOFS:
        r, y, yf = ts[f"reference_{d}"], ts[f"response_{d}"], ts[f"response_full_{d}"]
        rms = lambda v: float(np.sqrt(np.mean(v * v)))  # noqa: E731
        ref = rms(r)
        for name, ours in (
            ("rms_error", rms(r - y) / ref),
            ("full_error", rms(r - yf) / ref),
            ("out_of_band", rms(yf - y) / ref),
        ):
            reported = it[f"{name}_{d}"][last]
            # The CSV carries 5 decimals; the time histories 6 significant digits.
            assert abs(reported - ours) < 2e-5, f"{name} {d}: {reported} vs {ours}"
