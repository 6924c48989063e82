"""The console page's offline dev server: a synthetic run behind the console's HTTP contract.

It serves crates/console/web (the page and its vendored uPlot) exactly as the controller's
console does (same paths, same Content-Security-Policy), with a made-up run: the lifecycle
walked in ~12 s, sine poses, actuator feedback, nodes, and with ``--vib`` a vibration snapshot
(FRF, PSD with bands, levels, sine, replication). Commands check the token and Origin like the
real server. It is for working on the page without a controller build; the browser tests run
against the real binary (conftest.py). Not a mock of the runtime: nothing here is asserted on
as if it were the controller.

    python tests/browser/fixture_server.py [--port 8081] [--vib]
"""

from __future__ import annotations

import argparse
import json
import math
import secrets
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

WEB = Path(__file__).resolve().parents[2] / "crates" / "console" / "web"
ASSETS = {
    "app.js": ("app.js", "text/javascript; charset=utf-8"),
    "app.css": ("app.css", "text/css; charset=utf-8"),
    "uPlot.iife.min.js": ("vendor/uPlot.iife.min.js", "text/javascript; charset=utf-8"),
    "uPlot.min.css": ("vendor/uPlot.min.css", "text/css; charset=utf-8"),
}
CSP = "default-src 'self'"
STATES = [("unconfigured", 0.3), ("commissioning", 0.7), ("inactive", 0.5), ("pressurising", 1.0),
          ("homing", 1.0), ("running", 8.0), ("stopping", 1.0), ("depressurised", 0.5), ("finalized", 1e9)]
ACT = ["S1", "S2", "S3", "T1", "T2", "T3"]


class Run:
    """The synthetic run: a 1 kHz 'loop' integrated on demand, frames at 50/s."""

    def __init__(self, vib: bool):
        self.t0 = time.monotonic()
        self.vib = vib
        self.paused = False
        self.profile_t = 0.0
        self.last = 0.0
        self.sum_sq = [0.0] * 6
        self.sum_sq_ref = [0.0] * 6
        self.peak = [0.0] * 6
        self.n = 0
        self.log: list[dict] = []
        self.lock = threading.Lock()
        self.state = "unconfigured"
        self.cycles = 0

    def state_at(self, t: float) -> str:
        acc = 0.0
        for name, d in STATES:
            acc += d
            if t < acc:
                return name
        return "finalized"

    def pose(self, pt: float) -> tuple[list[float], list[float]]:
        ref = [0.0132 * math.sin(2 * math.pi * (0.5 + 0.1 * i) * pt) for i in range(6)]
        err = [1e-4 * math.sin(2 * math.pi * (3 + i) * pt + i) for i in range(6)]
        return ref, err

    def advance(self) -> dict:
        with self.lock:
            now = time.monotonic() - self.t0
            while self.last < now:
                self.last += 1e-3
                self.cycles += 1
                s = self.state_at(self.last)
                if s != self.state:
                    self.log.append({"t": self.last, "level": "info", "source": "runtime", "text": f"state {s}"})
                    self.state = s
                if s == "running" and not self.paused:
                    self.profile_t += 1e-3
                    ref, err = self.pose(self.profile_t)
                    self.n += 1
                    for i in range(6):
                        self.sum_sq[i] += err[i] ** 2
                        self.sum_sq_ref[i] += ref[i] ** 2
                        self.peak[i] = max(self.peak[i], abs(err[i]))
            ref, err = self.pose(self.profile_t)
            n = max(self.n, 1)
            return {
                "seq": self.cycles // 20, "t": self.last, "state": self.state,
                "cause": "profile_end" if self.state in ("stopping", "depressurised", "finalized") else "",
                "paused": self.paused, "profile_t": self.profile_t, "duration": 8.0,
                "ref": ref, "meas": [r - e for r, e in zip(ref, err)], "err": err,
                "len": [0.75 + 0.5 * r for r in ref], "force": [2000 * math.sin(self.last + i) for i in range(6)],
                "pa": [80e5 + 5e5 * math.sin(self.last + i) for i in range(6)],
                "pb": [80e5 - 5e5 * math.sin(self.last + i) for i in range(6)],
                "spool": [0.2 * math.sin(3 * self.last + i) for i in range(6)],
                "clips": 0, "period": 1e-3 + 2e-6 * math.sin(self.last * 7), "jitter": 8e-6 + 4e-6 * abs(math.sin(self.last)),
                "overruns": 0, "cycles": self.cycles,
                "nodes": [{"name": a, "bus": "can0", "nmt": "operational", "heartbeat_age": 0.01,
                           "stale_cycles": 0, "feedback_age": 0.0, "drive": "operation_enabled", "fresh": True, "emcy": 0} for a in ACT]
                + [{"name": "IO", "bus": "can1", "nmt": "operational", "heartbeat_age": 0.02,
                    "stale_cycles": 0, "feedback_age": 0.0, "drive": None,
                    "fresh": True, "emcy": 0x3210 if self.last > 4 else 0}],
                "hpu": {"stage": "high" if self.state in ("homing", "running") else "off"},
                "track": {"n": self.n, "rms": [math.sqrt(s / n) for s in self.sum_sq],
                          "peak": list(self.peak), "ref_rms": [math.sqrt(s / n) for s in self.sum_sq_ref],
                          "len_rms": [math.sqrt(s / n) * 0.5 for s in self.sum_sq],
                          "len_peak": [p * 0.5 for p in self.peak]},
            }

    def vib_snapshot(self) -> dict:
        f = [10 * 2 ** (k / 12) for k in range(60)]
        ref = [[1e-3 * (1 if 20 < x < 500 else 0.1) for x in f] for _ in range(6)]
        ctl = [[r * 10 ** (0.1 * math.sin(x / 17 + i)) for r, x in zip(ref[i], f)] for i in range(6)]
        return {
            "kind": "random",
            "frf": {"f": f, "mag": [[1 / (1 + (x / (60 + 10 * i)) ** 2) for x in f] for i in range(6)],
                    "coh": [[0.98 - 0.2 * (x > 400) for x in f] for _ in range(6)]},
            "psd": {"f": f, "control": ctl, "reference": ref, "tol_db": [-3, 3], "abort_db": [-6, 6],
                    "coherence": None, "phase": None},
            "levels": {"steps": [-12, -6, 0], "current": 1, "time_at_level": time.monotonic() - self.t0},
            "sine": None, "replication": {"iteration": [1, 2, 3], "error": [[0.3] * 6, [0.1] * 6, [0.04] * 6]},
        }


def make_handler(run: Run, token: str, origin_ok: set[str]):
    class H(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def log_message(self, *a):  # quiet
            pass

        def send(self, code: int, body: bytes, ctype: str) -> None:
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Content-Security-Policy", CSP)
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def json(self, code: int, obj) -> None:
            self.send(code, json.dumps(obj).encode(), "application/json")

        def do_GET(self):
            p = self.path.split("?")[0]
            if p == "/":
                return self.send(200, (WEB / "index.html").read_bytes(), "text/html; charset=utf-8")
            if p.startswith("/assets/") and p[8:] in ASSETS:
                rel, ctype = ASSETS[p[8:]]
                return self.send(200, (WEB / rel).read_bytes(), ctype)
            if p == "/api/info":
                return self.json(200, self.info())
            if p == "/api/snapshot":
                return self.json(200, {"frame": run.advance(), "vib": run.vib_snapshot() if run.vib else None,
                                       "log": run.log[-50:]})
            if p == "/api/stream":
                return self.stream()
            self.json(404, {"ok": False, "error": "not found"})

        def info(self):
            return {"version": "fixture", "table": "reference", "deployment": "fixture", "rate_hz": 1000,
                    "update_hz": 50, "dof": ["x", "y", "z", "roll", "pitch", "yaw"], "actuators": ACT,
                    "nodes": [{"name": a, "bus": "can0"} for a in ACT] + [{"name": "IO", "bus": "can1"}],
                    "test": {"kind": "random", "file": "fixture.toml"} if run.vib else None}

        def stream(self):
            self.send_response(200)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Cache-Control", "no-store")
            self.send_header("Content-Security-Policy", CSP)
            self.end_headers()
            sent_log = len(run.log)
            try:
                self.wfile.write(f"event: info\ndata: {json.dumps(self.info())}\n\n".encode())
                k = 0
                while True:
                    fr = run.advance()
                    out = f"event: frame\ndata: {json.dumps(fr)}\n\n"
                    for line in run.log[sent_log:]:
                        out += f"event: log\ndata: {json.dumps(line)}\n\n"
                    sent_log = len(run.log)
                    if run.vib and k % 25 == 0:
                        out += f"event: vib\ndata: {json.dumps(run.vib_snapshot())}\n\n"
                    self.wfile.write(out.encode())
                    self.wfile.flush()
                    k += 1
                    time.sleep(0.02)
            except (BrokenPipeError, ConnectionResetError):
                return

        def do_POST(self):
            p = self.path.split("?")[0]
            name = p.removeprefix("/api/command/")
            origin = self.headers.get("Origin")
            if origin is not None and origin not in origin_ok:
                return self.json(403, {"ok": False, "error": f"foreign Origin {origin}"})
            if not p.startswith("/api/command/") or name not in ("pause", "resume", "stop", "abort", "emergency"):
                return self.json(404, {"ok": False, "error": f"unknown command {name}"})
            given = self.headers.get("X-Shaketable-Token")
            if given is None or not secrets.compare_digest(given, token):
                return self.json(401, {"ok": False, "error": "missing or wrong operator token"})
            if name in ("pause", "resume"):
                run.paused = name == "pause"
            run.log.append({"t": run.last, "level": "warn", "source": f"console {self.client_address[0]}",
                            "text": f"command {name} accepted"})
            self.json(200, {"ok": True, "command": name})

    return H


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, default=8081)
    ap.add_argument("--vib", action="store_true", help="also serve a vibration snapshot")
    a = ap.parse_args()
    run = Run(a.vib)
    token = secrets.token_hex(32)
    tok = Path("fixture-token")
    tok.write_text(token + "\n")
    tok.chmod(0o600)
    srv = ThreadingHTTPServer(("127.0.0.1", a.port), None)
    port = srv.server_address[1]
    srv.RequestHandlerClass = make_handler(run, token, {f"http://127.0.0.1:{port}", f"http://localhost:{port}"})
    srv.daemon_threads = True
    print(f"console: http://127.0.0.1:{port}/ token file {tok.resolve()}", flush=True)
    srv.serve_forever()


if __name__ == "__main__":
    main()
