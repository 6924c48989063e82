"""The telemetry reader (``shaketable.telemetry``) on a file the controller wrote:
``shaketable simulate --telemetry DIR`` runs the default 6-DOF sine on the in-memory bus and
writes ``simulate.npy`` and ``simulate.json``; the reader must give one record per cycle, the
metadata with the file hashes, state and cause names, and a truncated file (writer killed
before it fixed the header) read from its size."""

from __future__ import annotations

import re
import subprocess

import numpy as np
import pytest
from cli import shaketable_binary as _binary

from shaketable import telemetry




@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("telemetry")
    res = subprocess.run(
        [str(_binary()), "simulate", "--telemetry", str(out)],
        check=True,
        capture_output=True,
        text=True,
    )
    return out, res.stdout


def test_one_record_per_cycle_and_the_metadata(run):
    out, stdout = run
    t = telemetry.load(out / "simulate.npy")
    n = len(t.records)
    assert n > 10_000
    assert f"telemetry: {n} records, 0 dropped" in stdout
    assert t.meta["records"] == n
    assert t.meta["dropped"] == 0
    assert t.meta["software"].startswith("shaketable ")
    for k in ("table_sha256", "deployment_sha256", "profile_sha256"):
        assert len(t.meta[k]) == 64
    assert t.meta["final_state"] == "finalized"
    # Cycle counter and time increase strictly, one period apart.
    assert np.all(np.diff(t.records["cycle"]) == 1)
    dt = np.diff(t.records["t"])
    np.testing.assert_allclose(dt, 1.0 / t.meta["rate_hz"], rtol=1e-6)


def test_state_and_cause_names(run):
    out, _ = run
    t = telemetry.load(out / "simulate")
    names = t.state_names()
    assert names[-1] == "finalized"
    # The lifecycle in order, each state once.
    seen = [s for i, s in enumerate(names) if i == 0 or names[i - 1] != s]
    assert seen[-6:] == ["pressurising", "homing", "running", "stopping", "depressurised", "finalized"]
    assert t.cause_name(0) == "none"
    assert t.cause_name(int(t.records["cause"][-1])) == t.meta["cause"]
    running = t.records[np.array(names) == "running"]
    assert len(running) > 9_000
    # Vector fields keep their shape: six actuator lengths, finite while running.
    assert running["len"].shape == (len(running), 6)
    assert np.all(np.isfinite(running["len"]))


def test_a_file_whose_writer_did_not_finish_is_read_from_its_size(run, tmp_path):
    out, _ = run
    full = telemetry.load(out / "simulate.npy")
    raw = (out / "simulate.npy").read_bytes()
    with open(out / "simulate.npy", "rb") as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            np.lib.format.read_array_header_1_0(f)
        else:
            np.lib.format.read_array_header_2_0(f)
        offset = f.tell()
    header = bytearray(raw[:offset])
    # What the writer leaves before it finishes: the header's count is 0.
    m = re.search(rb"'shape': \( *(\d+), *\)", bytes(header))
    assert m is not None and int(m.group(1)) == len(full.records), bytes(header)
    zero = b"'shape': (0,)"
    header[m.start() : m.end()] = zero + b" " * (m.end() - m.start() - len(zero))
    rec = full.records.dtype.itemsize
    keep = 100
    (tmp_path / "cut.npy").write_bytes(bytes(header) + raw[offset : offset + keep * rec + rec // 2])
    cut = telemetry.load(tmp_path / "cut.npy")
    assert len(cut.records) == keep
    assert cut.meta == {}
    np.testing.assert_array_equal(cut.records["len"], full.records["len"][:keep])
