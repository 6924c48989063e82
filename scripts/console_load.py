#!/usr/bin/env python3
"""The loop's overruns and wake-up jitter of `shaketable simulate --realtime` without a
console, with a console and no viewer, and with ten reading viewers plus one that never
reads (docs/console.md, "Data path and its real-time guarantees"). Each run is the default
profile, paced on the real clock; the figures are the run report's `cycles … overruns …
wake-up jitter p50/p99/p99.9/max …` line. Usage:

    scripts/console_load.py [--bin target/release/shaketable] [--runs 1]
"""
import argparse
import re
import socket
import subprocess
import sys
import threading
import time


def viewer(addr, stop, counts, i):
    """Reads the stream until `stop`; counts its frame events."""
    host, port = addr.rsplit(":", 1)
    s = socket.create_connection((host, int(port)))
    s.sendall(f"GET /api/stream HTTP/1.1\r\nHost: {addr}\r\n\r\n".encode())
    s.settimeout(1.0)
    buf = b""
    while not stop.is_set():
        try:
            chunk = s.recv(65536)
        except socket.timeout:
            continue
        except OSError:
            break
        if not chunk:
            break
        buf += chunk
        counts[i] += buf.count(b"event: frame\n")
        buf = buf[buf.rfind(b"\n") + 1:]
    s.close()


def stalled(addr, stop):
    """Asks for the stream and never reads."""
    host, port = addr.rsplit(":", 1)
    s = socket.create_connection((host, int(port)))
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.sendall(f"GET /api/stream HTTP/1.1\r\nHost: {addr}\r\n\r\n".encode())
    stop.wait()
    s.close()


def run(binary, console, viewers):
    args = [binary, "simulate", "--realtime"]
    if console:
        args += ["--console", "127.0.0.1:0"]
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stop = threading.Event()
    threads, counts = [], [0] * viewers
    t_view = None
    err_lines = []
    if console:
        for line in p.stderr:
            err_lines.append(line)
            m = re.match(r"console: http://(\S+)/ token file (.+)$", line.strip())
            if m:
                addr = m.group(1)
                break
        for i in range(viewers):
            t = threading.Thread(target=viewer, args=(addr, stop, counts, i), daemon=True)
            t.start()
            threads.append(t)
        if viewers:
            t = threading.Thread(target=stalled, args=(addr, stop), daemon=True)
            t.start()
            threads.append(t)
        t_view = time.monotonic()
    out, err = p.communicate()
    stop.set()
    elapsed = time.monotonic() - t_view if t_view else None
    m = re.search(r"cycles (\d+)\s+overruns (\d+)\s+wake-up jitter p50/p99/p99.9/max (\S+ \S+ \S+ \S+|\S+)", out)
    line = next((l for l in out.splitlines() if "overruns" in l), "?")
    return {
        "exit": p.returncode,
        "line": line.strip(),
        "frames_per_viewer_per_s": [round(c / elapsed, 1) for c in counts] if elapsed and viewers else [],
        "overruns": int(m.group(2)) if m else None,
        "cycles": int(m.group(1)) if m else None,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/shaketable")
    ap.add_argument("--runs", type=int, default=1)
    a = ap.parse_args()
    for k in range(a.runs):
        for name, console, viewers in [
            ("no console", False, 0),
            ("console, no viewer", True, 0),
            ("console, 10 viewers + 1 stalled", True, 10),
        ]:
            r = run(a.bin, console, viewers)
            print(f"run {k + 1} {name}: exit {r['exit']}; {r['line']}")
            if r["frames_per_viewer_per_s"]:
                fps = r["frames_per_viewer_per_s"]
                print(f"    frames/s per reading viewer: min {min(fps)} max {max(fps)}")
            sys.stdout.flush()


if __name__ == "__main__":
    main()
