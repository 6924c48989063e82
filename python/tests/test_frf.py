"""frf_h1 against an independent H1 built from scipy.signal.csd, and on a known system."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

import shaketable

FS = 1000.0


def _system(n: int, seed: int = 3, noise: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Six white drives through a coupled system: y = G · lowpass(x) + noise."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, 6))
    g = np.eye(6) + 0.05 * rng.standard_normal((6, 6))
    b, a = scipy.signal.butter(2, 80.0, fs=FS)
    y = scipy.signal.lfilter(b, a, x, axis=0) @ g.T
    y += noise * rng.standard_normal(y.shape)
    return x, y


def _scipy_h1(x: np.ndarray, y: np.ndarray, frame: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    kw = dict(fs=FS, nperseg=frame, noverlap=frame // 2, window="hann")
    f, _ = scipy.signal.csd(x[:, 0], x[:, 0], **kw)
    gxx = np.empty((f.size, 6, 6), complex)
    gyx = np.empty((f.size, 6, 6), complex)
    gyy = np.empty((f.size, 6), float)
    for i in range(6):
        gyy[:, i] = scipy.signal.csd(y[:, i], y[:, i], **kw)[1].real
        for j in range(6):
            # csd(a, b) = E[conj(A) B]: G_xx[i, j] = E[X_i conj(X_j)] = csd(x_j, x_i).
            gxx[:, i, j] = scipy.signal.csd(x[:, j], x[:, i], **kw)[1]
            gyx[:, i, j] = scipy.signal.csd(x[:, j], y[:, i], **kw)[1]
    h = np.einsum("kij,kjl->kil", gyx[1:], np.linalg.inv(gxx[1:]))
    num = np.einsum("kij,kjl,klm->kim", gyx[1:], np.linalg.inv(gxx[1:]), np.conj(np.transpose(gyx[1:], (0, 2, 1))))
    coh = np.real(np.diagonal(num, axis1=1, axis2=2)) / gyy[1:]
    return f[1:], h, coh


@pytest.mark.parametrize("frame", [256, 1024])
def test_h1_matches_scipy_cross_spectra(frame: int) -> None:
    x, y = _system(40 * frame, noise=0.05)
    f, h, coh = shaketable.frf_h1(x, y, FS, frame=frame)
    fs_, hs, cs = _scipy_h1(x, y, frame)
    assert f.shape == fs_.shape and np.allclose(f, fs_, rtol=0, atol=1e-12)
    assert h.shape == (f.size, 6, 6) and h.dtype == np.complex128
    scale = np.max(np.abs(hs))
    assert np.max(np.abs(h - hs)) < 1e-9 * scale
    assert np.max(np.abs(coh - np.clip(cs, 0, 1))) < 1e-9


def test_h1_recovers_the_known_system_and_band_selects_lines() -> None:
    x, y = _system(60 * 1024)
    f, h, coh = shaketable.frf_h1(x, y, FS, frame=1024, band=(5.0, 40.0))
    assert f.min() >= 5.0 and f.max() <= 40.0
    rng = np.random.default_rng(3)
    rng.standard_normal((60 * 1024, 6))
    g = np.eye(6) + 0.05 * rng.standard_normal((6, 6))
    b, a = scipy.signal.butter(2, 80.0, fs=FS)
    _, lp = scipy.signal.freqz(b, a, worN=f, fs=FS)
    want = lp[:, None, None] * g[None]
    assert np.max(np.abs(h - want)) < 2e-2
    assert coh.min() > 0.99


def test_bad_records_name_the_argument() -> None:
    x, y = _system(20 * 1024)
    with pytest.raises(ValueError, match="response"):
        shaketable.frf_h1(x, y[:-1], FS)
    with pytest.raises(ValueError, match="drive"):
        shaketable.frf_h1(x[:2000], y[:2000], FS)
    bad = x.copy()
    bad[77, 3] = np.nan
    with pytest.raises(ValueError, match="drive: row 77"):
        shaketable.frf_h1(bad, y, FS)
    with pytest.raises(ValueError, match="frame"):
        shaketable.frf_h1(x, y, FS, frame=1000)
    with pytest.raises(ValueError, match=r"\(N, 6\)"):
        shaketable.frf_h1(x[0], y[0], FS)
    with pytest.raises(TypeError, match="drive"):
        shaketable.frf_h1(x.astype(np.float32), y, FS)


def test_identification_from_a_runs_telemetry(tmp_path) -> None:
    """The hardware workflow: run a random profile (here `shaketable simulate`; on the rack
    PC `shaketable run` writes the same telemetry), then H1 from the set-point accelerations
    to the measured ones (platform accelerometer for x, y, z; second differences of the
    platform sensor's attitude for roll, pitch, yaw): the closed loop tracks, so |H_dd| ≈ 1
    with high coherence in the profile's band below 10 Hz."""
    import subprocess

    from cli import ROOT
    from cli import shaketable_binary as _binary

    from shaketable import telemetry

    text = (ROOT / "configs/profiles/verify-random.toml").read_text()
    profile = tmp_path / "random12.toml"
    profile.write_text(text.replace("duration = 4.0", "duration = 12.0"))
    subprocess.run(
        [str(_binary()), "simulate", "--profile", str(profile), "--telemetry", str(tmp_path)],
        check=True,
        capture_output=True,
        text=True,
    )
    t = telemetry.load(tmp_path / "simulate.npy")
    running = np.array(t.state_names()) == "running"
    r = t.records[running]
    fs = float(t.meta["rate_hz"])
    drive = np.diff(r["sp_pose"], 2, axis=0) * fs**2
    response = np.hstack([r["pf_acc"][1:-1], np.diff(r["pf_pose"][:, 3:], 2, axis=0) * fs**2])
    # Below 10 Hz the loop tracks (|H| rises towards the oil column above it, docs/vibration.md).
    f, h, coh = shaketable.frf_h1(drive, response, fs, frame=1024, band=(4.0, 10.0))
    assert f.size >= 6
    gain = np.abs(np.diagonal(h, axis1=1, axis2=2))
    assert np.all((gain > 0.85) & (gain < 1.15)), gain.round(3)
    assert coh.min() > 0.9, coh.min()
