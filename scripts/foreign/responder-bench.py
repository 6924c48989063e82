"""How fast a Python SYNC responder can be in the emulated guest (scripts/foreign/
responder-bench.sh runs it): `r N SECONDS RATE` answers each SYNC on vcan0..vcan3 with N
frames per bus from raw CAN sockets (no python-can, no python-canopen); `s N SECONDS RATE`
sends the SYNCs at RATE and counts the rounds whose 4*N answers all arrived within 0.8 of the
period, with the SYNC -> last answer latency of those rounds."""
import select
import socket
import struct
import sys
import time
FMT = struct.Struct("=IB3x8s")
def sock(ifc, ids):
    s = socket.socket(socket.PF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    flt = b"".join(struct.pack("=II", i, 0x7FF) for i in ids)
    s.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FILTER, flt)
    s.bind((ifc,))
    return s
def responder(nper, secs):
    socks = [sock(f"vcan{b}", [0x80, 0x201, 0x202]) for b in range(4)]
    end = time.monotonic() + secs + 2
    vals = [0] * 16
    while time.monotonic() < end:
        r, _, _ = select.select(socks, [], [], 0.5)
        for s in r:
            f = s.recv(16)
            cid = FMT.unpack(f)[0]
            if cid != 0x80:
                continue
            for k in range(nper):
                vals[k] += 1
                s.send(FMT.pack(0x181 + k, 8, struct.pack("<hhi", vals[k], 0, vals[k])))
def sender(nper, secs, rate):
    socks = [sock(f"vcan{b}", [0x181 + k for k in range(nper)]) for b in range(4)]
    tx = [sock(f"vcan{b}", [0x7FF]) for b in range(4)]
    per = 1.0 / rate
    lat = []; miss = 0
    t = time.monotonic() + 0.5
    end = t + secs
    while t < end:
        while time.monotonic() < t: time.sleep(max(0, t - time.monotonic()))
        t0 = time.monotonic()
        for s in tx: s.send(FMT.pack(0x80, 0, b"\0" * 8))
        want = 4 * nper; got = 0
        while got < want:
            left = t + per * 0.8 - time.monotonic()
            if left <= 0: break
            r, _, _ = select.select(socks, [], [], left)
            for s in r:
                s.recv(16); got += 1
        if got < want:
            miss += 1
            # drain
            for s in socks:
                s.setblocking(False)
                try:
                    while True: s.recv(16)
                except BlockingIOError: pass
                s.setblocking(True)
        else:
            lat.append(time.monotonic() - t0)
        t += per
    lat.sort()
    n = len(lat)
    q = lambda p: lat[min(n - 1, int(p * n))] * 1e3 if n else float("nan")
    print(f"BENCH rate {rate} Hz, {nper}/bus x4: complete {n}, missed {miss}; latency ms p50 {q(.5):.2f} p99 {q(.99):.2f} max {q(1):.2f}", flush=True)
if __name__ == "__main__":
    role, nper, secs, rate = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
    responder(nper, secs) if role == "r" else sender(nper, secs, rate)
