"""python-canopen 2.4.1 as a FOREIGN MASTER, two uses:

probe: against any CiA 301 slave (the project's `shaketable-drive-sim`, today's profile or
  `--profile cia408`, or the foreign nodes of nodes.py): RemoteNodes from the EDS files given,
  every readable object of each EDS read by SDO (counts of answers and aborts), a foreign
  mapping written to TPDO1 by the CiA 301 procedure (COB-ID invalid, sub 0 = 0, entries,
  sub 0 = n, COB-ID valid) and read back, then with transmission type 255 (event timer 0) the
  TPDO must NOT follow the SYNCs (no frame repeating unchanged data: a device may send on a
  change of the mapped data), with type 1 it must follow every SYNC.
    master.py probe --bus vcan0 [--fd] --node 1=valve.eds [--map 1=0x6041,0x6381:01] ...
  (--node ID@BUS=EDS: a node on another bus than --bus)
  --map ID=auto (default) picks the first mappable readable objects of the profile area.

commission: a small standard master over a standard deployment (the schema of
  configs/deployment-cia408.toml), the stand-in for `shaketable run` that proves the foreign
  nodes and the VM plumbing: identity (0x1000 low 16 bits = profile, 0x1018 vendor/product)
  compared with the deployment, 0x6042 = 1 and 0x6043 written and read back, 0x6314:01 = 0,
  PDO maps built from the deployment's signals within each node's capacity (each entry read
  back), heartbeat producer, NMT start, SYNC at --rate, the CiA 408 state machine driven
  DISABLED -> HOLD -> ACTIVE (status word flags checked), the power unit pressurised through
  the I/O outputs, a spool step that must move the cylinder the position sensor reports, and
  a hold; then stops. A refusal prints one line naming node, object and value and exits 1;
  a valve fault while ACTIVE (EMCY + status word FAULT_*) is reported and exits 4.
    master.py commission --deployment DEP.toml [--rate 10] [--seconds 6]
Prints "PROBE ..." / "MASTER ..." lines and "N passed, M failed" per probe.
"""

import argparse
import struct
import sys
import threading
import time
import tomllib
import os

import canopen

# python-can interface: socketcan (the VM); "virtual" for an in-process run on a host without AF_CAN.
IFACE = os.environ.get("FOREIGN_CAN_INTERFACE", "socketcan")
from canopen import objectdictionary as odmod
from canopen.sdo import SdoAbortedError, SdoCommunicationError

PROFILE_NUMBER = {"cia408": 408, "cia406": 406, "cia401": 401, "cia404": 404}
ST_NAMES = {0b0000: "NOT_READY", 0b1000: "INIT", 0b1001: "DISABLED", 0b1011: "HOLD",
            0b1111: "ACTIVE", 0b0001: "FAULT_DISABLED", 0b0011: "FAULT_HOLD",
            0b0111: "FAULT_REACTION"}
TYPES = {"u8": ("<B", 8), "i8": ("<b", 8), "u16": ("<H", 16), "i16": ("<h", 16),
         "u32": ("<I", 32), "i32": ("<i", 32)}


def say(prefix, msg):
    print(f"{prefix} {msg}", flush=True)


class Counter:
    """Frames of one COB-ID, and how many repeated the previous frame's data."""

    def __init__(self, cob):
        self.cob, self.n, self.last, self.repeats = cob, 0, None, 0

    def reset(self):
        self.n, self.repeats = 0, 0

    def __call__(self, can_id, data, timestamp):
        self.n += 1
        if bytes(data) == self.last:
            self.repeats += 1
        self.last = bytes(data)


def readable_entries(od):
    for obj in od.values():
        if isinstance(obj, odmod.ODVariable):
            yield obj
        else:
            for sub in obj.values():
                yield sub


def pick_mapping(od):
    """The first mappable readable objects of the profile area, up to 64 bits."""
    out, bits = [], 0
    for v in readable_entries(od):
        if v.index < 0x6000 or not v.pdo_mappable or not v.readable:
            continue
        if bits + len(v) > 64 or len(out) == 2:
            break
        out.append((v.index, v.subindex, len(v)))
        bits += len(v)
    return out


def parse_entries(od, spec):
    out = []
    for e in spec.split(","):
        idx, _, sub = e.partition(":")
        idx, sub = int(idx, 0), int(sub, 16) if sub else 0
        obj = od.get(idx)
        if obj is None:
            raise SystemExit(f"master.py: 0x{idx:04X} not in the EDS")
        if isinstance(obj, odmod.ODVariable):
            v = obj
        else:
            v = obj.get(sub) or obj.get(1)
        out.append((v.index, v.subindex, len(v)))
    return out


def probe(a):
    nets = {}

    def network(bus):
        if bus not in nets:
            nets[bus] = canopen.Network()
            nets[bus].connect(interface=IFACE, channel=bus, fd=a.fd)
        return nets[bus]
    passed = failed = 0

    def check(ok, what):
        nonlocal passed, failed
        say("PROBE", f"{'ok  ' if ok else 'FAIL'} {what}")
        if ok:
            passed += 1
        else:
            failed += 1
    maps = dict(m.split("=", 1) for m in a.map)
    for spec in a.node:
        network(spec.split("=", 1)[0].partition("@")[2] or a.bus)
    time.sleep(0.5)
    for spec in a.node:
        nid, eds = spec.split("=", 1)
        nid, _, bus = nid.partition("@")
        net = network(bus or a.bus)
        nid = int(nid, 0)
        node = canopen.RemoteNode(nid, eds)
        node.sdo.RESPONSE_TIMEOUT = a.sdo_timeout
        net.add_node(node)
        tag = f"node {nid} ({os.path.basename(eds)})"
        # Every readable object of the EDS.
        ok = aborts = 0
        lines = []
        for v in readable_entries(node.object_dictionary):
            # Below 0x1000: data type definitions (python-canopen lists the DummyUsage
            # entries as objects), not values to read.
            if not v.readable or v.index < 0x1000:
                continue
            try:
                node.sdo.upload(v.index, v.subindex)
                ok += 1
            except SdoAbortedError as e:
                aborts += 1
                lines.append(f"0x{v.index:04X}:{v.subindex:02X} abort 0x{e.code:08X}")
            except SdoCommunicationError as e:
                aborts += 1
                lines.append(f"0x{v.index:04X}:{v.subindex:02X} no answer ({e})")
        for l in lines[:20]:
            say("PROBE", f"  {tag}: {l}")
        check(aborts == 0 and ok > 0, f"{tag}: {ok} readable objects read, {aborts} aborted")
        # A foreign mapping on TPDO1.
        od = node.object_dictionary
        m = maps.get(str(nid), "auto")
        entries = pick_mapping(od) if m == "auto" else parse_entries(od, m)
        desc = ", ".join(f"0x{i:04X}:{s:02X}/{b}" for i, s, b in entries)
        try:
            cob = node.sdo.upload(0x1800, 1)
            cob = struct.unpack("<I", cob)[0] & 0x7FF
            sdo = node.sdo

            def w(i, s, fmt, v):
                sdo.download(i, s, struct.pack(fmt, v))
            w(0x1800, 1, "<I", 0x80000000 | cob)
            w(0x1A00, 0, "<B", 0)
            for k, (i, s, b) in enumerate(entries, 1):
                w(0x1A00, k, "<I", i << 16 | s << 8 | b)
            w(0x1A00, 0, "<B", len(entries))
            w(0x1800, 2, "<B", 255)
            w(0x1800, 1, "<I", cob)
            back = [struct.unpack("<I", sdo.upload(0x1A00, k))[0] for k in range(1, len(entries) + 1)]
            n_back = sdo.upload(0x1A00, 0)[0]
            want = [i << 16 | s << 8 | b for i, s, b in entries]
            check(back == want and n_back == len(entries),
                  f"{tag}: foreign mapping {{{desc}}} on TPDO1 (0x{cob:03X}) accepted and read back")
        except SdoAbortedError as e:
            check(False, f"{tag}: foreign mapping {{{desc}}} on TPDO1: SDO abort 0x{e.code:08X}")
            continue
        except SdoCommunicationError as e:
            check(False, f"{tag}: foreign mapping {{{desc}}}: no answer ({e})")
            continue
        # Transmission types on SYNC.
        cnt = Counter(cob)
        net.subscribe(cob, cnt)
        node.nmt.send_command(0x01)
        time.sleep(0.3)
        syncs = a.syncs
        for ttype in (255, 1):
            try:
                sdo.download(0x1800, 2, bytes([ttype]))
            except SdoAbortedError as e:
                check(False, f"{tag}: transmission type {ttype}: SDO abort 0x{e.code:08X}")
                continue
            time.sleep(0.3)
            cnt.reset()
            for _ in range(syncs):
                net.send_message(0x80, b"")
                time.sleep(1.0 / a.rate)
            time.sleep(0.3)
            if ttype == 255:
                # Event-driven (CiA 301): never because of a SYNC; a device may send on a
                # change of the mapped data (a plant stepping on SYNC changes it every
                # period), so a frame is wrong only when it repeats unchanged data.
                check(cnt.repeats == 0,
                      f"{tag}: type 255, event timer 0: TPDO1 sent {cnt.n} times on {syncs} SYNCs, "
                      f"{cnt.repeats} with unchanged data (not sent because of the SYNC)")
            else:
                check(cnt.n >= syncs - 1, f"{tag}: type 1: TPDO1 sent {cnt.n} times on {syncs} SYNCs")
        node.nmt.send_command(0x80)
        net.unsubscribe(cob, cnt)
    for net in nets.values():
        net.disconnect()
    print(f"probe: {passed} passed, {failed} failed", flush=True)
    return 1 if failed else 0


# --- commission ---------------------------------------------------------------------------
class Refused(Exception):
    pass


def load(path):
    with open(path, "rb") as f:
        d = tomllib.load(f)
    d["_dir"] = os.path.dirname(os.path.abspath(path))
    return d


def commission(a):
    dep = load(a.deployment)
    can = dep["can"]
    nets = {}
    for b in can["bus"]:
        n = canopen.Network()
        n.connect(interface=IFACE, channel=b["interface"])
        nets[b["name"]] = n
    nodes = {}
    boot = {}
    for c in can["node"]:
        net = nets[c["bus"]]
        rn = canopen.RemoteNode(int(c["node_id"]), os.path.join(dep["_dir"], c["eds"]))
        rn.sdo.RESPONSE_TIMEOUT = a.sdo_timeout
        net.add_node(rn)
        nodes[c["name"]] = (c, rn, net)
        boot[c["name"]] = threading.Event()
        net.subscribe(0x700 + rn.id, lambda cid, d, t, n=c["name"]: boot[n].set())
    t0 = time.monotonic()
    say("MASTER", "waiting for boot-ups")
    try:
        rc = _commission(a, dep, can, nodes, nets, boot)
    except Refused as e:
        say("MASTER", f"refused: {e}")
        rc = 1
    for n in nets.values():
        try:
            n.sync.stop()
        except Exception:
            pass
        n.disconnect()
    say("MASTER", f"ended with {rc} after {time.monotonic() - t0:.1f} s")
    return rc


def _commission(a, dep, can, nodes, nets, boot):
    hb = int(can.get("heartbeat_period_ms", 100))
    deadline = time.monotonic() + a.boot_timeout
    for name, ev in boot.items():
        if not ev.wait(max(0.0, deadline - time.monotonic())):
            raise Refused(f"node {name}: no boot-up within {a.boot_timeout} s")
    say("MASTER", f"{len(boot)} boot-ups")
    # From here on each bus's socket receives only the SDO answers, TPDOs and EMCYs of its
    # nodes: the nodes' heartbeats (10 Hz each) would cost this Python process most of its
    # time under emulation (this stand-in does not consume them).
    for bus, net in nets.items():
        ids = [rn.id for c, rn, n in nodes.values() if n is net]
        cobs = sorted({0x80 + i for i in ids} | {0x580 + i for i in ids}
                      | {0x180 + 0x100 * k + i for i in ids for k in range(4)})
        try:
            net.bus.set_filters([{"can_id": c, "can_mask": 0x7FF, "extended": False} for c in cobs])
        except Exception as e:
            say("MASTER", f"filters not set: {e}")

    def retried(f):
        # One retry after a timeout: an emulated guest on a loaded host can stall a
        # Python SDO server for seconds.
        try:
            return f()
        except SdoCommunicationError:
            return f()

    def up(name, i, s, fmt):
        c, rn, _ = nodes[name]
        try:
            return struct.unpack(fmt, retried(lambda: rn.sdo.upload(i, s)))[0]
        except SdoAbortedError as e:
            raise Refused(f"node {name}, object 0x{i:04X}:{s:02X}: SDO abort 0x{e.code:08X}")
        except SdoCommunicationError as e:
            raise Refused(f"node {name}, object 0x{i:04X}:{s:02X}: no SDO answer ({e})")

    def down(name, i, s, fmt, v, check=True):
        c, rn, _ = nodes[name]
        try:
            retried(lambda: rn.sdo.download(i, s, struct.pack(fmt, v)))
        except SdoAbortedError as e:
            raise Refused(f"node {name}, object 0x{i:04X}:{s:02X}: writing 0x{v:X}: SDO abort 0x{e.code:08X}")
        except SdoCommunicationError as e:
            raise Refused(f"node {name}, object 0x{i:04X}:{s:02X}: no SDO answer ({e})")
        if check:
            back = up(name, i, s, fmt)
            if back != v:
                raise Refused(f"node {name}, object 0x{i:04X}:{s:02X}: read back {back} after writing {v}")

    # Signals per node, from the actuators and the I/O section.
    tx = {n: [] for n in nodes}     # node -> [(index, sub, type, key)]
    rx = {n: [] for n in nodes}
    for act in can["actuator"]:
        an = act["name"]
        v = act["valve"]
        rx[v].append((0x6040, 0, "u16", (an, "control")))
        sp = act.get("spool", {"object": 0x6300, "sub": 1, "type": "i16"})
        rx[v].append((sp.get("object", 0x6300), sp.get("sub", 1), sp.get("type", "i16"), (an, "spool")))
        tx[v].append((0x6041, 0, "u16", (an, "status")))
        for what in ("spool_actual", "position", "pressure_a", "pressure_b"):
            s = act.get(what)
            if s:
                tx[s["node"]].append((s["object"], s.get("sub", 0), s["type"], (an, what)))
    io = can["io"]
    tx[io["node"]].insert(0, (io["inputs"]["object"], io["inputs"].get("sub", 0), "u8", ("io", "inputs")))
    rx[io["node"]].append((io["outputs"]["object"], io["outputs"].get("sub", 0), "u8", ("io", "outputs")))

    values = {}
    layouts = {}        # cob -> (node, [(type, key)])
    rpdo_out = {}       # node -> [(cob, [(type, key)])]
    t_comm = time.monotonic()
    for name, (c, rn, net) in nodes.items():
        t_node = time.monotonic()
        prof = c["profile"]
        dt = up(name, 0x1000, 0, "<I")
        if dt & 0xFFFF != PROFILE_NUMBER[prof]:
            raise Refused(f"node {name}, object 0x1000: device type 0x{dt:08X}, expected profile {PROFILE_NUMBER[prof]} (0x{PROFILE_NUMBER[prof]:04X}) in the low 16 bits")
        for s, key, what in ((1, "vendor_id", "vendor id"), (2, "product_code", "product code")):
            got = up(name, 0x1018, s, "<I")
            want = c.get(key)
            if want is not None and got != want:
                raise Refused(f"node {name}, object 0x1018:{s:02X}: {what} 0x{got:08X}, expected 0x{want:08X}")
        if prof == "cia408":
            down(name, 0x6042, 0, "<b", 1)
            down(name, 0x6043, 0, "<b", int(c.get("control_mode", 2)))
            down(name, 0x6314, 1, "<h", 0)
        for kind, sigs in (("tx", tx[name]), ("rx", rx[name])):
            comm, mapping, base = (0x1800, 0x1A00, 0x180) if kind == "tx" else (0x1400, 0x1600, 0x200)
            od = rn.object_dictionary
            n, cur, bits = 0, [], 0
            groups = []
            for sig in sigs:
                b = TYPES[sig[2]][1]
                cap = max(od[mapping + n].subindices) if (mapping + n) in od else 0
                if cur and (bits + b > 64 or len(cur) >= cap):
                    groups.append(cur)
                    n, cur, bits = n + 1, [], 0
                cur.append(sig)
                bits += b
            if cur:
                groups.append(cur)
            for n, g in enumerate(groups):
                if comm + n not in od:
                    raise Refused(f"node {name}: needs {len(groups)} {kind.upper()}PDOs, 0x{comm + n:04X} not in its EDS")
                cob = base + 0x100 * n + rn.id
                down(name, comm + n, 1, "<I", 0x80000000 | cob)
                down(name, mapping + n, 0, "<B", 0)
                for k, (i, s, ty, _) in enumerate(g, 1):
                    down(name, mapping + n, k, "<I", i << 16 | s << 8 | TYPES[ty][1])
                down(name, mapping + n, 0, "<B", len(g))
                down(name, comm + n, 2, "<B", 1)
                down(name, comm + n, 1, "<I", cob)
                lay = [(ty, key) for _, _, ty, key in g]
                if kind == "tx":
                    layouts[cob] = (name, lay)
                else:
                    rpdo_out.setdefault(name, []).append((cob, lay))
        down(name, 0x1017, 0, "<H", hb)
        say("MASTER", f"node {name}: commissioned in {time.monotonic() - t_node:.2f} s")
    say("MASTER", f"commissioning took {time.monotonic() - t_comm:.1f} s")

    emcy = []
    lock = threading.Lock()

    rounds = {"frames": 0, "complete": 0, "cycles": 0}

    def on_tpdo(cob, data, timestamp):
        name, lay = layouts[cob]
        off = 0
        with lock:
            rounds["frames"] += 1
            for ty, key in lay:
                fmt, b = TYPES[ty]
                if off + b // 8 <= len(data):
                    values[key] = struct.unpack_from(fmt, data, off)[0]
                off += b // 8

    def on_emcy(cob, data, timestamp):
        code = struct.unpack_from("<H", data)[0] if len(data) >= 2 else 0
        emcy.append((cob - 0x80, code))
        if code:
            say("MASTER", f"EMCY from node {cob - 0x80}: 0x{code:04X}")

    for name, (c, rn, net) in nodes.items():
        for cob in [k for k, v in layouts.items() if v[0] == name]:
            net.subscribe(cob, on_tpdo)
        net.subscribe(0x80 + rn.id, on_emcy)
    cmd = {}

    def send_rpdos():
        for name, lst in rpdo_out.items():
            _, rn, net = nodes[name]
            for cob, lay in lst:
                data = b"".join(struct.pack(TYPES[ty][0], cmd.get(key, 0)) for ty, key in lay)
                net.send_message(cob, data)

    for net in nets.values():
        net.send_message(0, bytes([0x01, 0]))
    period = 1.0 / a.rate
    acts = [x["name"] for x in can["actuator"]]
    valve_of = {x["name"]: x["valve"] for x in can["actuator"]}

    def cycle(n=1):
        for _ in range(n):
            with lock:
                # Every TPDO of the last SYNC in before this one (what a master's
                # freshness check by SYNC needs).
                if rounds["cycles"]:
                    rounds["complete"] += rounds["frames"] >= len(layouts)
                rounds["cycles"] += 1
                rounds["frames"] = 0
            send_rpdos()
            for net in nets.values():
                net.send_message(0x80, b"")
            time.sleep(period)

    def states():
        with lock:
            return {x: ST_NAMES.get(values.get((x, "status"), 0) & 0xF, "?") for x in acts}

    def faulted():
        return {x: s for x, s in states().items() if s.startswith("FAULT")}

    need = [(x, w) for x in acts for w in ("status", "position", "pressure_a", "pressure_b")]
    for k in range(1, 51):
        cycle()
        missing = [n for n in need if n not in values]
        if not missing:
            say("MASTER", f"TPDOs of every node after {k} SYNCs")
            break
    else:
        raise Refused(f"no TPDO data for {missing[:6]} ({len(missing)} signals) after 50 SYNCs")
    # Power unit: low stage + dump valve closed, then high stage.
    cmd[("io", "outputs")] = 0b101
    cycle(3)
    cmd[("io", "outputs")] = 0b111
    for k in range(30):
        cycle()
        if values.get(("io", "inputs"), 0) & 0b100:
            break
    if not values.get(("io", "inputs"), 0) & 0b100:
        raise Refused(f"node {io['node']}, object 0x{io['inputs']['object']:04X}: inputs 0x{values.get(('io', 'inputs'), 0):02X}, pressure ok (bit 2) never set")
    for cw, want in ((0x1, "DISABLED"), (0x3, "HOLD"), (0x7, "ACTIVE")):
        for x in acts:
            cmd[(x, "control")] = cw
        for k in range(1, 31):
            cycle()
            bad = {x: s for x, s in states().items() if s != want}
            if not bad or faulted():
                break
        if faulted():
            break
        if bad:
            raise Refused(f"control word 0x{cw:04X}: states {bad} after 30 SYNCs, expected {want}")
        say("MASTER", f"all valves {want} after {k} SYNCs")
    # Spool steps: +5 % on the first half of the actuators, then hold.
    x0 = {x: values.get((x, "position")) for x in acts}
    t_end = time.monotonic() + a.seconds
    while time.monotonic() < t_end and not faulted():
        for i, x in enumerate(acts):
            cmd[(x, "spool")] = 819 if i % 2 == 0 else -819
        cycle()
    for x in acts:
        cmd[(x, "spool")] = 0
    # Until the positions settle: nodes that lag a few periods report the steps late.
    last, same = None, 0
    start = [x0[x] for x in acts]
    for k in range(60):
        cycle()
        now = [values.get((x, "position")) for x in acts]
        same = same + 1 if now == last else 0
        last = now
        if (same >= 3 and now != start) or faulted():
            break
    say("MASTER", f"SYNC rounds with every TPDO in within the period: {rounds['complete']}/{rounds['cycles'] - 1}")
    f = faulted()
    if f:
        for x in acts:
            cmd[(x, "control")] = 0x3
        cycle(3)
        codes = ", ".join(f"node {n} 0x{c:04X}" for n, c in emcy if c)
        say("MASTER", f"fault: {f}; EMCY {codes or 'none'}; table held (other valves {sorted(set(states().values()))})")
        return 4
    moved = {x: values.get((x, "position"), 0) - (x0[x] or 0) for x in acts}
    say("MASTER", f"position counts moved: {moved}")
    wrong = [x for i, x in enumerate(acts) if (moved[x] > 1000) != (i % 2 == 0) or abs(moved[x]) < 1000]
    if wrong:
        raise Refused(f"cylinders {wrong} did not follow their spool (moved {moved})")
    for x in acts:
        cmd[(x, "control")] = 0x3
    cycle(3)
    cmd[("io", "outputs")] = 0
    for x in acts:
        cmd[(x, "control")] = 0x1
    cycle(3)
    say("MASTER", f"finalized: valves {sorted(set(states().values()))}")
    return 0


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sp = p.add_subparsers(dest="cmd", required=True)
    pr = sp.add_parser("probe")
    pr.add_argument("--bus", required=True)
    pr.add_argument("--fd", action="store_true")
    pr.add_argument("--node", action="append", required=True, help="ID[@BUS]=EDS")
    pr.add_argument("--map", action="append", default=[], help="ID=auto|0xIDX[:SUB],...")
    pr.add_argument("--syncs", type=int, default=8)
    pr.add_argument("--rate", type=float, default=10.0)
    pr.add_argument("--sdo-timeout", type=float, default=5.0)
    cm = sp.add_parser("commission")
    cm.add_argument("--deployment", required=True)
    cm.add_argument("--rate", type=float, default=10.0)
    cm.add_argument("--seconds", type=float, default=2.0)
    cm.add_argument("--boot-timeout", type=float, default=20.0)
    cm.add_argument("--sdo-timeout", type=float, default=5.0)
    sv = sp.add_parser("serve", help="read probe/commission command lines from a FIFO (one import of canopen for many runs)")
    sv.add_argument("--ctl", required=True)
    a = p.parse_args()
    if a.cmd != "serve":
        sys.exit(probe(a) if a.cmd == "probe" else commission(a))
    if not os.path.exists(a.ctl):
        os.mkfifo(a.ctl)
    say("MASTER", "listening")
    while True:
        with open(a.ctl) as f:
            while True:
                line = f.readline()
                if not line:
                    break
                words = line.split()
                if not words:
                    continue
                if words[0] == "quit":
                    return
                name, argv = words[0], words[1:]
                say("MASTER-BEGIN", name)
                try:
                    b = p.parse_args(argv)
                    rc = probe(b) if b.cmd == "probe" else commission(b)
                except SystemExit as e:
                    rc = e.code if isinstance(e.code, int) else 2
                except Exception as e:
                    say("MASTER", f"error: {type(e).__name__}: {e}")
                    rc = 2
                say("MASTER-END", f"{name} rc={rc}")


if __name__ == "__main__":
    main()
