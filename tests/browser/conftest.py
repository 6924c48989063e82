"""Fixtures of the browser tests: headless Debian Chromium under Playwright, and a helper that
starts ``$SHAKETABLE_BIN simulate --realtime --console 127.0.0.1:0 …`` and finds the console's
address and token file in the line the controller prints on stderr
(``console: http://127.0.0.1:PORT/ token file PATH``).

Chromium is /usr/bin/chromium from Debian (scripts/stages/browser.sh installs it); Playwright
never downloads a browser (PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1, no ``playwright install``).
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = "/usr/bin/chromium"
BANNER = re.compile(r"console: (http://[^\s/]+)/? token file (\S+)")
DOF = ["x", "y", "z", "roll", "pitch", "yaw"]
ACT = ["S1", "S2", "S3", "T1", "T2", "T3"]


def shaketable_bin() -> str:
    b = os.environ.get("SHAKETABLE_BIN")
    if not b:
        pytest.fail("SHAKETABLE_BIN is not set (scripts/stages/browser.sh sets it to the built binary)")
    return b


def load_telemetry_module():
    """python/shaketable/telemetry.py by path (pure Python + NumPy, no extension module)."""
    spec = importlib.util.spec_from_file_location("st_telemetry", ROOT / "python" / "shaketable" / "telemetry.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["st_telemetry"] = mod  # its dataclass looks itself up there
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


@dataclass
class Run:
    """A running ``shaketable simulate`` with its console."""

    proc: subprocess.Popen
    out_dir: Path
    stdout: list[str] = field(default_factory=list)
    stderr: list[str] = field(default_factory=list)
    url: str = ""
    token_file: Path | None = None

    @property
    def token(self) -> str:
        assert self.token_file is not None
        return self.token_file.read_text().strip()

    def wait(self, timeout: float = 120.0) -> str:
        """Waits for the run to end; returns stdout + stderr. Kills it on time-out and fails."""
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            pytest.fail(f"simulate did not end within {timeout} s:\n{self.text()}")
        time.sleep(0.2)  # the reader threads take the last lines
        return self.text()

    def text(self) -> str:
        return "".join(self.stdout) + "".join(self.stderr)

    def telemetry(self):
        return load_telemetry_module().load(self.out_dir / "telemetry" / "simulate.npy")

    def post(self, name: str, token: str | None = None, origin: str | None = None) -> tuple[int, str]:
        """POSTs a command with urllib (not the page): (HTTP status, body)."""
        req = urllib.request.Request(f"{self.url}/api/command/{name}", data=b"", method="POST")
        if token is not None:
            req.add_header("X-Shaketable-Token", token)
        if origin is not None:
            req.add_header("Origin", origin)
        try:
            with urllib.request.urlopen(req, timeout=5) as r:
                return r.status, r.read().decode()
        except urllib.error.HTTPError as e:
            return e.code, e.read().decode()


def _reader(stream, sink: list[str], banner: threading.Event, run: Run) -> None:
    for line in iter(stream.readline, ""):
        sink.append(line)
        m = BANNER.search(line)
        if m and not banner.is_set():
            run.url = m.group(1)
            run.token_file = Path(m.group(2))
            banner.set()
    stream.close()


def start_simulate(out_dir: Path, *args: str, timeout: float = 60.0) -> Run:
    """Starts ``simulate --realtime --console 127.0.0.1:0 --telemetry OUT/telemetry [--plant
    reduced] ARGS`` and returns once its console line is printed (fails if the process ends
    first)."""
    out_dir = out_dir.resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    # The reduced plant unless the caller names one: on the rack PC the plant is the table,
    # not work on the loop's CPU, and on a shared 2-vCPU host the full model's hundreds of
    # microseconds a cycle leave the loop too little slack for the host's own stalls (a live
    # random test on it once tripped `valve_model_mismatch` after 81 overruns in 6 s).
    plant = [] if "--plant" in args else ["--plant", "reduced"]
    cmd = [shaketable_bin(), "simulate", "--realtime", "--console", "127.0.0.1:0",
           "--telemetry", str(out_dir / "telemetry"), *plant, *args]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1)
    run = Run(proc, out_dir)
    banner = threading.Event()
    for s, sink in ((proc.stdout, run.stdout), (proc.stderr, run.stderr)):
        threading.Thread(target=_reader, args=(s, sink, banner, run), daemon=True).start()
    t0 = time.monotonic()
    while not banner.wait(0.1):
        if proc.poll() is not None or time.monotonic() - t0 > timeout:
            proc.kill()
            proc.wait()
            pytest.fail(f"no console line from {' '.join(cmd)}:\n{run.text()}")
    return run


def parse_report(text: str) -> dict:
    """The final text report's figures: per DOF RMS/peak error and RMS reference (mm or mrad),
    per actuator RMS/peak length error (mm), loop figures, clips, the end."""
    dof = {}
    for m in re.finditer(r"^\s+(x|y|z|roll|pitch|yaw)\s+([\d.]+) (?:mm|mrad)\s+([\d.]+) \S+\s+([\d.]+) ", text, re.M):
        dof[m.group(1)] = tuple(float(m.group(k)) for k in (2, 3, 4))
    act = {m.group(1): (float(m.group(2)), float(m.group(3)))
           for m in re.finditer(r"\b(S[123]|T[123]) ([\d.]+)/([\d.]+) mm", text)}
    loop = re.search(r"^loop: cycles (\d+)\s+overruns (\d+)\s+wake-up jitter p50/p99/p99.9/max "
                     r"([\d.]+)/([\d.]+)/([\d.]+)/([\d.]+) µs", text, re.M)
    clips = re.search(r"commands clipped by the limiter: (\d+)", text)
    end = re.search(r"^final state: (\w+); cause: .*\[(\w+)\]", text, re.M)
    return {
        "dof": dof, "act": act,
        "cycles": int(loop.group(1)) if loop else None,
        "overruns": int(loop.group(2)) if loop else None,
        "jitter_us": tuple(float(loop.group(k)) for k in (3, 4, 5, 6)) if loop else None,
        "clips": int(clips.group(1)) if clips else None,
        "final_state": end.group(1) if end else None,
        "cause": end.group(2) if end else None,
    }


def long_profile(tmp: Path, seconds: float) -> Path:
    """The default profile (configs/profiles/sine6.toml) lasting `seconds` instead of 10 s."""
    src = (ROOT / "configs" / "profiles" / "sine6.toml").read_text()
    out, n = re.subn(r"^duration = 10\.0", f"duration = {seconds:.1f}", src, flags=re.M)
    assert n == 1, "configs/profiles/sine6.toml: no `duration = 10.0` line"
    p = tmp.resolve() / "sine6-long.toml"
    p.write_text(out)
    return p


def browser_deployment(tmp: Path) -> Path:
    """The default deployment for a shared CI host: the loop on SCHED_FIFO (when the host
    grants it; `require_realtime` stays false) on a CPU of its own (LOOP_CPU), a 1 s heartbeat timeout and a 250 ms period
    watchdog instead of 3 ms (the VM stages' bounds), so
    that a host busy with the browser and the build does not end the run in `period_missed`
    before the console is looked at. Everything else is configs/deployment.toml as shipped."""
    src = (ROOT / "configs" / "deployment.toml").read_text()
    out, n = re.subn(r"^# fifo_priority = 80 .*$", "fifo_priority = 70", src, flags=re.M)
    assert n == 1, "configs/deployment.toml: the commented fifo_priority line moved"
    # The VM stages' bounds (scripts/system): a 1 s heartbeat consumer time, so the period
    # watchdog may be 250 ms, the largest the deployment accepts. A 50 ms bound still ended
    # a pause test in `period_missed` once on the 2-core CI host with Chromium rendering.
    out, n = re.subn(r"^# max_period_ms = 3.0 .*$", "max_period_ms = 250.0", out, flags=re.M)
    assert n == 1, "configs/deployment.toml: the commented max_period_ms line moved"
    out, n = re.subn(r"^heartbeat_timeout_ms = 250$", "heartbeat_timeout_ms = 1000", out, flags=re.M)
    assert n == 1, "configs/deployment.toml: heartbeat_timeout_ms moved"
    if LOOP_CPU is not None:
        out, n = re.subn(r"^# cpu_affinity = \[1\] .*$", f"cpu_affinity = [{LOOP_CPU}]", out, flags=re.M)
        assert n == 1, "configs/deployment.toml: the commented cpu_affinity line moved"
    p = tmp.resolve() / "deployment-browser.toml"
    p.write_text(out)
    return p


def _loop_cpu() -> int | None:
    """The CPU the tests give the control loop alone (the highest this process may use), or
    None on a one-CPU host."""
    cpus = sorted(os.sched_getaffinity(0))
    return cpus[-1] if len(cpus) > 1 else None


#: The loop's CPU: the rack PC's layout (docs/runtime.md: the loop thread pinned to a CPU of
#: its own, `[loop] cpu_affinity`), so that the browser, the stream readers and the console's
#: own threads, all on the other CPUs, compete with the loop only through the console's data
#: path, which is what these tests measure, and not for its CPU.
LOOP_CPU = _loop_cpu()


@pytest.fixture(scope="session", autouse=True)
def loop_cpu_kept_free():
    """Moves every thread of this test process to the CPUs other than LOOP_CPU before anything
    starts (Chromium, Playwright's driver, the simulate processes and their threads inherit
    it; a simulate's loop thread then moves itself to LOOP_CPU from `[loop] cpu_affinity`)."""
    if LOOP_CPU is None:
        yield None
        return
    others = set(os.sched_getaffinity(0)) - {LOOP_CPU}
    for tid in os.listdir("/proc/self/task"):
        os.sched_setaffinity(int(tid), others)
    yield LOOP_CPU


@pytest.fixture(scope="session")
def browser(loop_cpu_kept_free):
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} missing: scripts/stages/browser.sh installs Debian's chromium")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox"])
        yield b
        b.close()


class PageErrors(list):
    """Console errors and uncaught exceptions of a page (favicon 404 aside)."""


@pytest.fixture
def page(browser):
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    pg = ctx.new_page()
    errors = PageErrors()
    pg.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))

    def on_console(m):
        url = (m.location or {}).get("url", "")
        # Chromium logs every 4xx as "Failed to load resource": expected for the favicon the
        # server does not have and for the commands the tests expect to be refused.
        # And the stream's reconnect once the run has ended and its server is gone.
        expected = m.text.startswith("Failed to load resource") and (
            "favicon" in url or "/api/command/" in url
            or ("/api/stream" in url and "ERR_CONNECTION_REFUSED" in m.text))
        if m.type == "error" and not expected:
            errors.append(f"console.{m.type}: {m.text} {m.location}")

    pg.on("console", on_console)
    pg.errors = errors
    yield pg
    ctx.close()


def state(pg) -> dict:
    """The page's `window.console_state`, the parts the tests read."""
    return pg.evaluate("""() => { const s = window.console_state; return {
        frames: s.frames, rate: s.rate, conn: s.conn, ready: !!s.ready,
        states_visited: s.states_visited, points: s.points, appended: s.appended,
        frame: s.frame, vib: s.vib, info: s.info, log: s.log.length, commands: s.commands,
        errors: s.errors }; }""")
