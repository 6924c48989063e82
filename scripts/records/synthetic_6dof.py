"""Writes configs/profiles/records/synthetic-6dof.csv: a deterministic 6-DOF acceleration
record (seed 20261215) for the time-waveform replication tests — a road-vehicle-like
transient: band-limited (1.5–25 Hz) random on all six DOFs under a build-up/decay envelope,
with two shock-like bursts on z. Translations in g, rotations in rad/s², 500 Hz, 10 s.
Run: python3 scripts/records/synthetic_6dof.py"""
import numpy as np
from pathlib import Path

fs, T, seed = 500.0, 10.0, 20261215
n = int(fs * T)
rng = np.random.default_rng(seed)
t = np.arange(n) / fs
f = np.fft.rfftfreq(n, 1 / fs)
band = (f >= 1.5) & (f <= 25.0)
taper = np.where(band, np.sin(np.pi * np.clip((f - 1.5) / 2.0, 0, 0.5)) ** 2 *
                 np.sin(np.pi * np.clip((25.0 - f) / 4.0, 0, 0.5)) ** 2 * 4 / 4, 0.0)
env = np.clip(t / 2.0, 0, 1) ** 2 * np.exp(-np.clip(t - 6.0, 0, None) / 1.2)
env *= np.sin(np.pi * np.clip(t / 0.5, 0, 0.5)) * np.sin(np.pi * np.clip((T - t) / 0.5, 0, 0.5))
peaks = [0.20, 0.20, 0.25, 2.0, 2.0, 2.5]  # g, g, g, rad/s², rad/s², rad/s²
cols = []
for d in range(6):
    spec = taper * np.exp(2j * np.pi * rng.random(f.size)) / np.maximum(f, 1.0) ** 0.5
    x = np.fft.irfft(spec, n) * env
    if d == 2:
        for tc in (4.0, 7.0):
            g = np.exp(-0.5 * ((t - tc) / 0.03) ** 2) * np.cos(2 * np.pi * 12.0 * (t - tc))
            x += 2.5 * np.abs(x).max() * g
    # Band-limit again (the bursts) and scale to the peak.
    X = np.fft.rfft(x)
    X[~band] = 0
    x = np.fft.irfft(X * np.where(band, 1.0, 0.0), n) * env
    cols.append(x / np.abs(x).max() * peaks[d])
out = Path(__file__).resolve().parents[2] / "configs/profiles/records/synthetic-6dof.csv"
with open(out, "w") as fh:
    fh.write(f"# Synthetic 6-DOF acceleration record (deterministic, seed {seed}), for replication tests.\n")
    fh.write("# Columns: time (s), x, y, z acceleration (g), roll, pitch, yaw acceleration (rad/s^2). 500 Hz, 10 s.\n")
    fh.write("time,ax_g,ay_g,az_g,roll_radps2,pitch_radps2,yaw_radps2\n")
    for i in range(n):
        fh.write(f"{t[i]:.4f}," + ",".join(f"{c[i]:.6f}" for c in cols) + "\n")
print(out, n, "rows")
