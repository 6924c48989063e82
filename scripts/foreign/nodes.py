"""Foreign CANopen devices for the standard-profile tests: python-canopen LocalNodes built from
the hand-written EDS files in eds/ (fictional vendor ACME, 0x000A11CE), one per valve (CiA 408),
position sensor (CiA 406) and I/O module (CiA 401) of a standard deployment, over a small plant.

What python-canopen's LocalNode gives: the SDO server on an object dictionary from an EDS.
What this file adds (LocalNode 2.4.1 has no slave-side PDO engine): NMT slave with boot-up and
reset, heartbeat producer (0x1017) and consumer (0x1016), dynamic PDO mapping by SDO with the
CiA 301 checks (mapping only while the PDO is invalid and sub-index 0 is 0, mappable objects
only, capacity and 64-bit length, transmission types 0-240 / 254 / 255), TPDOs on SYNC from the
mapping the master wrote, synchronous RPDOs applied at the next SYNC, EMCY, the CiA 408 device
state machine on 0x6040 -> 0x6041 (R M H D flags; 0x6300 effective only in ACTIVE with
0x6042 = 1), and fault injection.

Plant: each valve's effective spool (0x6300:01 / full scale in ACTIVE with device mode 1, the
hold set-point 0x6314:01 in HOLD and FAULT_HOLD, 0 otherwise) drives its cylinder by the
turbulent orifice law at the supply pressure the power unit holds (the I/O module's outputs
0x6200:01: low/high stage, dump valve); position sensors report the length in counts
(deployment scale/offset), the I/O modules the E-stop chain / HPU ready / pressure ok inputs and
chamber pressures A/B that balance a static load.

Usage:
  nodes.py --deployment DEP.toml [options]          nodes boot at once, run until SIGTERM
  nodes.py --deployment DEP.toml --ctl FIFO         server: reads commands from FIFO:
      setup NAME [options]   (re)build all nodes with these options, silent until `boot`
      boot                   boot-up messages, heartbeats start (NMT pre-operational)
      down                   all nodes silent (tasks stopped, buses closed)
      quit
    and prints "NODES ready NAME", "NODES booted", "NODES down" lines (flushed).
Options (NODE is a node name of the deployment):
  --vendor-id NODE=0xVALUE      the node reports another vendor id in 0x1018:01
  --drop-object NODE=0xINDEX    the node lacks this object
  --eds NODE=PATH               the node is built from another EDS than the deployment names
  --capacity NODE=N             N entries per PDO mapping (fewer than its EDS)
  --local-mode NODE=abort|ignore  valve in local mode: 0x6042 writes abort (0x08000021) or
                                are accepted and ignored (reads back the shipped value)
  --fault NODE=SECONDS:CODE[:hold|disabled]  SECONDS after the valve first went ACTIVE: EMCY
                                CODE, status word FAULT_REACTION, then FAULT_HOLD (default) or
                                FAULT_DISABLED; reset by the R edge of the control word
  --verbose                     log every NMT/state change
"""

import argparse
import math
import os
import struct
import sys
import threading
import time
import tomllib

import can
import canopen

# python-can interface: socketcan (the VM); "virtual" for an in-process run on a host without AF_CAN.
IFACE = os.environ.get("FOREIGN_CAN_INTERFACE", "socketcan")
from canopen import objectdictionary as odmod
from canopen.sdo import SdoAbortedError

# --- the plant ---------------------------------------------------------------------------------
# Oldest SYNC still answered, s (FOREIGN_SYNC_MAX_AGE; 0, the default, answers every SYNC
# however late: what the stand-in master at 5 Hz needs).
SYNC_MAX_AGE_S = float(os.environ.get("FOREIGN_SYNC_MAX_AGE", "0"))
SUPPLY = 21.0e6          # Pa, the power unit's nominal pressure
TANK = 0.3e6             # Pa
LOW_STAGE = 0.4          # fraction of SUPPLY with the low-pressure stage only
ORIFICE = 2.5e-3 / math.sqrt(3.5e6)   # m^3/(s sqrt(Pa)) per metering edge at full opening
# Annulus areas (double-rod cylinders), static load pressures and home lengths of the
# reference table (configs/reference-table.toml): S1-S3 carry the platform, T1-T3 do not.
AREA = {"S": math.pi / 4 * (0.080 ** 2 - 0.056 ** 2), "T": math.pi / 4 * (0.100 ** 2 - 0.070 ** 2)}
LOAD = {"S": 1500.0 * 9.80665 / 3 / AREA["S"], "T": 0.0}
HOME = {"S": math.hypot(0.04, 2.0), "T": 1.1}
STROKE = {"S": (1.495, 2.505), "T": (0.85, 1.35)}


class Plant:
    """Six cylinders and the power unit. Each cylinder's length moves at the rate its valve's
    effective spool gives, integrated lazily (at the valve's SYNC, read at any time)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.supply = TANK
        self.supply_t = time.monotonic()
        self.outputs = 0
        self.cyl = {}

    def add(self, name):
        k = name[0]
        self.cyl[name] = {"L": HOME[k], "v": 0.0, "t": time.monotonic(), "k": k}

    def _supply_now(self, now):
        low, high, dump_closed = self.outputs & 1, self.outputs & 2, self.outputs & 4
        target = (SUPPLY if high else SUPPLY * LOW_STAGE if low else None) if dump_closed else TANK
        tau = 0.05 if target is not None and dump_closed else 0.1
        if target is None:          # pump off, dump valve shut: leakage only
            target, tau = TANK, 10.0
        dt = max(0.0, now - self.supply_t)
        self.supply += (target - self.supply) * (1.0 - math.exp(-dt / tau))
        self.supply_t = now
        return self.supply

    def set_outputs(self, outputs):
        with self.lock:
            self._supply_now(time.monotonic())
            self.outputs = outputs

    def supply_pressure(self):
        with self.lock:
            return self._supply_now(time.monotonic())

    def pressures(self, name):
        """Chamber pressures A and B, Pa: half the supply each, split by the static load."""
        ps = self.supply_pressure()
        c = self.cyl.get(name)
        load = LOAD[c["k"]] if c else 0.0
        mid = TANK + 0.5 * (ps - TANK)
        return max(0.0, mid + 0.5 * load), max(0.0, mid - 0.5 * load)

    def step(self, name, spool):
        """Integrates the length to now under the previous spool, then applies `spool`."""
        with self.lock:
            now = time.monotonic()
            ps = self._supply_now(now)
            c = self.cyl[name]
            lo, hi = STROKE[c["k"]]
            c["L"] = min(hi, max(lo, c["L"] + c["v"] * (now - c["t"])))
            c["t"] = now
            load = LOAD[c["k"]]
            span = max(0.0, ps - TANK)
            drop = 0.5 * (span - load) if spool >= 0 else 0.5 * (span + load)
            q = ORIFICE * spool * math.sqrt(max(0.0, drop))
            c["v"] = q / AREA[c["k"]]

    def length(self, name):
        with self.lock:
            c = self.cyl[name]
            lo, hi = STROKE[c["k"]]
            return min(hi, max(lo, c["L"] + c["v"] * (time.monotonic() - c["t"])))


# --- CiA 408 --------------------------------------------------------------------------------
# Status word bits 0-3 (D H M R) of each state.
ST = {"NOT_READY": 0b0000, "INIT": 0b1000, "DISABLED": 0b1001, "HOLD": 0b1011, "ACTIVE": 0b1111,
      "FAULT_DISABLED": 0b0001, "FAULT_HOLD": 0b0011, "FAULT_REACTION": 0b0111}
FAULT_REACTION_S = 0.3   # time in FAULT_REACTION before the fault state

# CiA 301 SDO abort codes used here.
ABORT_UNSUPPORTED = 0x06010000
ABORT_NOT_MAPPABLE = 0x06040041
ABORT_PDO_LENGTH = 0x06040042
ABORT_VALUE_RANGE = 0x06090030
ABORT_LOCAL_CONTROL = 0x08000021
ABORT_DEVICE_STATE = 0x08000022

NMT_NAMES = {0: "INITIALISING", 4: "STOPPED", 5: "OPERATIONAL", 127: "PRE-OPERATIONAL"}


def log(msg):
    print(f"NODES {msg}", flush=True)


def parse_int(s):
    return int(str(s), 0)


class Device:
    """One foreign node: a LocalNode plus the CiA 301 slave services LocalNode lacks."""

    def __init__(self, net, cfg, opts, plant, dep):
        self.net, self.cfg, self.plant, self.dep = net, cfg, plant, dep
        self.name, self.profile, self.id = cfg["name"], cfg["profile"], int(cfg["node_id"])
        self.verbose = opts.verbose
        eds = opts.eds.get(self.name) or os.path.join(dep["dir"], cfg["eds"])
        od = canopen.import_od(eds, self.id)
        drop = opts.drop.get(self.name, [])
        for idx in drop:
            obj = od.indices.pop(idx, None)
            if obj is not None:
                od.names.pop(obj.name, None)
        cap = opts.capacity.get(self.name)
        if cap is not None:
            for base in (0x1600, 0x1A00):
                for n in range(4):
                    rec = od.get(base + n)
                    if rec is None:
                        continue
                    for s in [s for s in rec.subindices if s > cap]:
                        rec.names.pop(rec.subindices.pop(s).name, None)
                    rec[0].max = cap
                    rec[0].default = min(rec[0].default or 0, cap)
        self.od = od
        self._objs = {}
        self._defaults = {}
        self.node = canopen.LocalNode(self.id, od)
        self.node._write_callbacks = [self.on_write]      # replaces NmtSlave.on_write (0x1017)
        self.node.add_read_callback(self.on_read)
        self.vendor = opts.vendor.get(self.name)
        self.local = opts.local.get(self.name)
        self.fault_plan = opts.fault.get(self.name)
        self.state = 0          # NMT
        self.hb_task = None
        self.consumer = {}      # node id -> [timeout s, last seen or None]
        self.subs = []          # (cob, callback) subscribed on the network
        self.filters = None     # the bus's kernel filter set (shared by its nodes)
        self.rpdo_subs = []
        self.pending = {}       # RPDO number -> data, applied at the next SYNC
        self.syncs_skipped = 0
        self.sync_count = 0
        self.tpdo_dirty = True
        self.tpdos = []
        self.tx_last = {}
        self.booted = False
        self.lock = threading.RLock()
        # Application state.
        self.dsm = "NOT_READY"
        self.control = 0
        self.fault_at = None
        self.first_active = None
        self.fault_cause = None
        self.reaction_until = None
        self.actuator = None
        self.spool_fs = 16384.0
        self.roles = {}         # (index, sub) -> (what, actuator, scale, offset, type)
        self.reset_application()

    # --- object dictionary access ---------------------------------------------------------
    def obj(self, idx, sub):
        key = (idx, sub)
        o = self._objs.get(key, self)
        if o is self:
            o = self.od.get(idx)
            if o is not None and not isinstance(o, odmod.ODVariable):
                o = o.get(sub)
            elif o is not None and sub != 0:
                o = None
            self._objs[key] = o
        return o

    def raw(self, idx, sub):
        """The stored bytes of an object, else its EDS value (the per-SYNC fast path: no
        read callbacks, no abort)."""
        d = self.node.data_store.get(idx)
        if d is not None:
            r = d.get(sub)
            if r is not None:
                return r
        key = (idx, sub)
        r = self._defaults.get(key)
        if r is None:
            o = self.obj(idx, sub)
            v = None if o is None else o.value if o.value is not None else o.default
            r = b"" if v is None else o.encode_raw(v)
            self._defaults[key] = r
        return r

    def get(self, idx, sub=0):
        o = self.obj(idx, sub)
        if o is None:
            return None
        r = self.raw(idx, sub)
        return o.decode_raw(r) if r else None

    def put(self, idx, sub, value):
        """Stores a value the device itself produces (no write checks)."""
        o = self.obj(idx, sub)
        if o is not None:
            self.node.data_store.setdefault(idx, {})[sub] = o.encode_raw(value)

    def has(self, idx, sub=0):
        return self.obj(idx, sub) is not None

    # --- resets -----------------------------------------------------------------------------
    def reset_communication(self):
        for idx in list(self.node.data_store):
            if 0x1000 <= idx < 0x2000:
                del self.node.data_store[idx]
        self.tpdo_dirty = True
        self.consumer = {}
        self.pending = {}
        self.sync_count = 0
        if self.vendor is not None:
            self.put(0x1018, 1, self.vendor)
        self.put(0x1018, 4, 0x00A10000 + self.id)

    def reset_application(self):
        for idx in list(self.node.data_store):
            if idx >= 0x2000:
                del self.node.data_store[idx]
        self.dsm = "INIT" if self.profile == "cia408" else "NOT_READY"
        self.control = 0
        self.fault_cause = None
        self.reaction_until = None
        if self.profile == "cia408" and self.local:
            self.put(0x604F, 0, 1)
        self.update_status()
        self.reset_communication()

    # --- network ------------------------------------------------------------------------------
    def attach(self):
        self.net.add_node(self.node)
        self.net.unsubscribe(0, self.node.nmt.on_command)
        self.subscribe(0, self.on_nmt)
        self.subscribe(self.get(0x1005, 0) & 0x7FF if self.has(0x1005) else 0x80, self.on_sync)

    def subscribe(self, cob, cb):
        self.net.subscribe(cob, cb)
        self.subs.append((cob, cb))

    def detach(self):
        self.stop_heartbeat()
        for cob, cb in self.subs + self.rpdo_subs:
            try:
                self.net.unsubscribe(cob, cb)
            except (KeyError, ValueError):
                pass
        self.subs, self.rpdo_subs = [], []

    def send(self, cob, data):
        try:
            # Straight to the bus (python-canopen's send_message adds a lock and a check).
            self.net.bus.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))
        except Exception as e:  # a full queue on vcan must not kill the notifier thread
            log(f"{self.name}: send 0x{cob:03X} failed: {e}")

    def boot(self):
        """Boot-up message, then pre-operational with the heartbeat 0x1017 asks for."""
        with self.lock:
            self.state = 0
            self.send(0x700 + self.id, [0])
            self.state = 127
            self.booted = True
            self.start_heartbeat()

    def start_heartbeat(self):
        self.stop_heartbeat()
        ms = self.get(0x1017, 0) or 0
        if ms > 0:
            self.hb_task = self.net.send_periodic(0x700 + self.id, [self.state], ms / 1000.0)

    def stop_heartbeat(self):
        if self.hb_task is not None:
            try:
                self.hb_task.stop()
            except Exception:
                pass
            self.hb_task = None

    def set_nmt(self, state):
        if state != self.state and self.verbose:
            log(f"{self.name}: NMT {NMT_NAMES.get(self.state)} -> {NMT_NAMES.get(state)}")
        self.state = state
        if self.hb_task is not None:
            self.hb_task.update([state])

    def on_nmt(self, can_id, data, timestamp):
        if len(data) < 2 or data[1] not in (0, self.id) or not self.booted:
            return
        cmd = data[0]
        with self.lock:
            if cmd == 0x01:
                self.compile_pdos()
                self.set_nmt(5)
            elif cmd == 0x02:
                self.set_nmt(4)
            elif cmd == 0x80:
                self.set_nmt(127)
            elif cmd in (0x81, 0x82):
                self.stop_heartbeat()
                for cob, cb in self.rpdo_subs:
                    self.net.unsubscribe(cob, cb)
                self.rpdo_subs = []
                if cmd == 0x81:
                    self.reset_application()
                else:
                    self.reset_communication()
                if self.verbose:
                    log(f"{self.name}: NMT reset {'node' if cmd == 0x81 else 'communication'}")
                self.boot()

    # --- SDO write checks and side effects ----------------------------------------------------
    def pdo_valid(self, comm):
        cob = self.get(comm, 1)
        return cob is not None and not cob & 0x80000000

    def check_entry(self, base, value):
        index, sub, bits = value >> 16, (value >> 8) & 0xFF, value & 0xFF
        if value == 0:
            return
        if base == 0x1600 and 0x0001 <= index <= 0x0007 and sub == 0:
            return      # dummy entries in RPDOs (DummyUsage)
        o = self.obj(index, sub)
        if o is None or not o.pdo_mappable or len(o) != bits:
            raise SdoAbortedError(ABORT_NOT_MAPPABLE)
        if base == 0x1A00 and not o.readable or base == 0x1600 and not o.writable:
            raise SdoAbortedError(ABORT_NOT_MAPPABLE)

    def on_write(self, index, subindex, od, data):
        with self.lock:
            value = od.decode_raw(data) if od.data_type in odmod.NUMBER_TYPES else data
            if 0x1600 <= index <= 0x1603 or 0x1A00 <= index <= 0x1A03:
                base = index & 0xFE00
                comm = index - 0x200
                if self.pdo_valid(comm):
                    raise SdoAbortedError(ABORT_DEVICE_STATE)
                if subindex == 0:
                    cap = max(s for s in self.od[index].subindices)
                    if value > cap:
                        raise SdoAbortedError(ABORT_PDO_LENGTH)
                    bits = 0
                    for s in range(1, value + 1):
                        e = self.get(index, s) or 0
                        self.check_entry(base, e)
                        bits += e & 0xFF
                    if bits > 64:
                        raise SdoAbortedError(ABORT_PDO_LENGTH)
                else:
                    if (self.get(index, 0) or 0) != 0:
                        raise SdoAbortedError(ABORT_DEVICE_STATE)
                    self.check_entry(base, value)
                self.tpdo_dirty = True
            elif 0x1400 <= index <= 0x1403 or 0x1800 <= index <= 0x1803:
                if subindex == 1:
                    old = self.get(index, 1)
                    both_valid = old is not None and not old & 0x80000000 and not value & 0x80000000
                    if both_valid and (old & 0x7FF) != (value & 0x7FF):
                        raise SdoAbortedError(ABORT_VALUE_RANGE)
                    if value & 0x20000000:      # 29-bit ids: classic 11-bit only
                        raise SdoAbortedError(ABORT_VALUE_RANGE)
                elif subindex == 2 and 241 <= value <= 253:
                    raise SdoAbortedError(ABORT_VALUE_RANGE)  # reserved / RTR-only types
                self.tpdo_dirty = True
            elif index == 0x1017:
                self.node.data_store.setdefault(index, {})[subindex] = bytes(data)
                if self.booted:
                    self.start_heartbeat()
            elif index == 0x1016 and subindex >= 1:
                nid, ms = (value >> 16) & 0xFF, value & 0xFFFF
                for k in [k for k, v in self.consumer.items() if v[2] == subindex]:
                    del self.consumer[k]
                if nid and ms:
                    self.consumer[nid] = [ms / 1000.0, None, subindex]
                    self.subscribe(0x700 + nid, self.on_heartbeat)
                    if self.filters is not None and 0x700 + nid not in self.filters:
                        self.filters.add(0x700 + nid)
                        set_filters(self.net, self.filters)
            elif index == 0x1019:
                if value == 1 or value > 240:
                    raise SdoAbortedError(ABORT_VALUE_RANGE)
                if any(self.pdo_valid(0x1800 + n) for n in range(4) if self.has(0x1800 + n)):
                    raise SdoAbortedError(ABORT_DEVICE_STATE)
            elif index == 0x6042 and self.profile == "cia408":
                if self.local == "abort":
                    raise SdoAbortedError(ABORT_LOCAL_CONTROL)
                if self.local == "ignore":
                    raise _Ignore()
            elif index == 0x6040:
                self.control_word(value)
            elif index == 0x6200 and subindex == 1 and self.profile == "cia401":
                self.io_outputs(value)

    def on_read(self, index, subindex, od):
        if self.profile == "cia406" and index == 0x6004:
            return self.position_count()
        return None

    def on_heartbeat(self, can_id, data, timestamp):
        c = self.consumer.get(can_id - 0x700)
        if c is not None:
            c[1] = time.monotonic()

    def check_consumers(self):
        now = time.monotonic()
        for nid, c in self.consumer.items():
            if c[1] is not None and now - c[1] > c[0]:
                c[1] = None     # reported once; monitoring restarts with the next heartbeat
                self.emcy(0x8130, f"heartbeat of node {nid} lost")
                if self.profile == "cia408":
                    self.enter_fault("heartbeat", "hold")

    # --- EMCY -----------------------------------------------------------------------------------
    def emcy(self, code, why):
        reg = 0x01 | (0x10 if code & 0xFF00 == 0x8100 else 0x80 if code & 0xF000 == 0x5000 else 0)
        if code == 0:
            reg = 0
        self.put(0x1001, 0, reg)
        if code:
            n = min(4, (self.get(0x1003, 0) or 0) + 1)
            for s in range(n, 1, -1):
                self.put(0x1003, s, self.get(0x1003, s - 1) or 0)
            self.put(0x1003, 1, code)
            self.put(0x1003, 0, n)
        self.send(0x80 + self.id, struct.pack("<HB5x", code, reg))
        log(f"{self.name}: EMCY 0x{code:04X} ({why})")

    # --- CiA 408 device state machine -------------------------------------------------------
    def update_status(self):
        if self.profile != "cia408":
            return
        sw = ST[self.dsm]
        if self.local:
            sw |= 1 << 4
        if getattr(self, "limited", False):
            sw |= 1 << 10
        self.put(0x6041, 0, sw)

    def control_word(self, cw):
        if self.profile != "cia408":
            return
        old = self.control
        self.control = cw
        rising_r = cw & 0x8 and not old & 0x8
        if self.dsm.startswith("FAULT"):
            if rising_r and self.dsm != "FAULT_REACTION" and self.fault_cause is not None:
                # The fault is gone (injected faults are one-shot): leave to the non-fault
                # state of the same level; the control word never raises the state here.
                self.emcy(0, f"fault reset from {self.dsm}")
                self.fault_cause = None
                self.dsm = "HOLD" if self.dsm == "FAULT_HOLD" else "DISABLED"
                self.put(0x603F, 0, 0)
                self.log_state("fault reset")
        else:
            mhd = cw & 0x7
            target = ("ACTIVE" if mhd == 0b111 else "HOLD" if mhd & 0b011 == 0b011
                      else "DISABLED" if mhd & 0b001 else "INIT")
            if target != self.dsm:
                self.dsm = target
                self.log_state(f"control word 0x{cw:04X}")
                if target == "ACTIVE" and self.first_active is None:
                    self.first_active = time.monotonic()
        self.update_status()

    def log_state(self, why):
        if self.verbose or self.dsm.startswith("FAULT"):
            log(f"{self.name}: {self.dsm} ({why})")

    def enter_fault(self, cause, final):
        if self.dsm.startswith("FAULT"):
            return
        self.fault_cause = cause
        self.fault_final = "FAULT_HOLD" if final == "hold" else "FAULT_DISABLED"
        self.dsm = "FAULT_REACTION"
        self.reaction_until = time.monotonic() + FAULT_REACTION_S
        self.log_state(cause)
        self.update_status()

    def tick_valve(self):
        now = time.monotonic()
        if (self.fault_plan and self.first_active is not None and self.fault_cause is None
                and not self.fault_plan.get("done") and now - self.first_active >= self.fault_plan["after"]):
            self.fault_plan["done"] = True
            self.put(0x603F, 0, self.fault_plan["code"])
            self.emcy(self.fault_plan["code"], "injected fault")
            self.enter_fault(f"injected 0x{self.fault_plan['code']:04X}", self.fault_plan["final"])
        if self.dsm == "FAULT_REACTION" and now >= self.reaction_until:
            self.dsm = self.fault_final
            self.log_state("fault reaction done")
            self.update_status()
        # The effective spool set-point.
        fs = 16384.0
        if self.dsm == "ACTIVE":
            sp = self.get(0x6300, 1) or 0 if (self.get(0x6042, 0) == 1) else 0
        elif self.dsm in ("HOLD", "FAULT_HOLD", "FAULT_REACTION"):
            sp = self.get(0x6314, 1) or 0
        else:
            sp = 0
        hi, lo = self.get(0x6320, 1), self.get(0x6321, 1)
        hi = 16384 if hi is None else hi
        lo = -16384 if lo is None else lo
        eff = min(hi, max(lo, sp))
        limited = eff != sp
        if limited != getattr(self, "limited", False):
            self.limited = limited
            self.update_status()
        if eff != getattr(self, "eff", None):
            self.eff = eff
            self.put(0x6310, 1, eff)
            self.put(0x6301, 1, eff)
        if self.actuator:
            self.plant.step(self.actuator, eff / fs)
            pa, pb = self.plant.pressures(self.actuator)
            self.put(0x6381, 1, int(max(-32768, min(32767, round((pa - pb) / 1e4)))))

    # --- CiA 406 / 401 application --------------------------------------------------------------
    def position_count(self):
        r = self.roles.get((0x6004, 0))
        if not r:
            return 0
        _, act, scale, offset, ty = r
        c = round((self.plant.length(act) - offset) / scale)
        return max(0, min(0xFFFFFFFF, c)) if ty == "u32" else max(-2 ** 31, min(2 ** 31 - 1, c))

    def io_outputs(self, value):
        if self.dep["io_node"] == self.name:
            self.plant.set_outputs(value)

    def tick_sensor(self):
        if self.profile == "cia406":
            self.put(0x6004, 0, self.position_count())
        elif self.profile in ("cia401", "cia404"):
            if self.dep["io_node"] == self.name:
                ps = self.plant.supply_pressure()
                inputs = 0b0011 | (0b0100 if ps >= 0.9 * SUPPLY else 0)
                self.put(self.dep["io_inputs"][0], self.dep["io_inputs"][1], inputs)
            cache = {}
            for (idx, sub), (what, act, scale, offset, ty) in self.roles.items():
                if what in ("pressure_a", "pressure_b"):
                    if act not in cache:
                        cache[act] = self.plant.pressures(act)
                    pa, pb = cache[act]
                    p = pa if what == "pressure_a" else pb
                    self.put(idx, sub, int(max(-32768, min(32767, round((p - offset) / scale)))))

    # --- PDOs ------------------------------------------------------------------------------------
    def compile_pdos(self):
        tpdos = []
        for n in range(4):
            if not self.has(0x1800 + n):
                continue
            cob = self.get(0x1800 + n, 1)
            if cob is None or cob & 0x80000000:
                continue
            entries = [self.get(0x1A00 + n, s) or 0 for s in range(1, (self.get(0x1A00 + n, 0) or 0) + 1)]
            entries = [(e >> 16, (e >> 8) & 0xFF, (e & 0xFF) // 8) for e in entries]
            tpdos.append((n, cob & 0x7FF, self.get(0x1800 + n, 2), entries))
        self.tpdos = tpdos
        for cob, cb in self.rpdo_subs:
            self.net.unsubscribe(cob, cb)
        self.rpdo_subs = []
        for n in range(4):
            if not self.has(0x1400 + n):
                continue
            cob = self.get(0x1400 + n, 1)
            if cob is None or cob & 0x80000000:
                continue
            cb = self.make_rpdo_handler(n)
            self.net.subscribe(cob & 0x7FF, cb)
            self.rpdo_subs.append((cob & 0x7FF, cb))
        self.tpdo_dirty = False

    def make_rpdo_handler(self, n):
        def handler(can_id, data, timestamp):
            if self.state != 5:
                return
            with self.lock:
                ttype = self.get(0x1400 + n, 2)
                if ttype is not None and ttype <= 240:
                    self.pending[n] = bytes(data)
                else:
                    self.apply_rpdo(n, bytes(data))
        return handler

    def apply_rpdo(self, n, data):
        bit = 0
        for s in range(1, (self.get(0x1600 + n, 0) or 0) + 1):
            e = self.get(0x1600 + n, s) or 0
            idx, sub, bits = e >> 16, (e >> 8) & 0xFF, e & 0xFF
            if bit + bits > 8 * len(data):
                return      # too short: CiA 301 says EMCY 0x8210; dropped
            raw = data[bit // 8:(bit + bits) // 8]
            bit += bits
            if 0x0001 <= idx <= 0x0007:
                continue
            o = self.obj(idx, sub)
            if o is None:
                continue
            try:
                self.node.set_data(idx, sub, raw)
            except (SdoAbortedError, _Ignore):
                pass

    def pack_tpdo(self, entries):
        return b"".join(self.raw(idx, sub)[:nbytes] for idx, sub, nbytes in entries)

    def on_sync(self, can_id, data, timestamp):
        if self.state not in (5, 127) or not self.booted:
            return
        # A SYNC read after the next one is due cannot be answered in its period: skip it
        # (a device answers each SYNC within its period or not at all; Python nodes under
        # emulation fall behind the master's 100 Hz, and a backlog would grow without end).
        if SYNC_MAX_AGE_S > 0 and time.time() - timestamp > SYNC_MAX_AGE_S:
            self.syncs_skipped += 1
            return
        with self.lock:
            if self.consumer:
                self.check_consumers()
            if self.state != 5:
                return
            if self.tpdo_dirty:
                self.compile_pdos()
            for n, d in sorted(self.pending.items()):
                self.apply_rpdo(n, d)
            self.pending = {}
            self.sync_count += 1
            if self.profile == "cia408":
                self.tick_valve()
            else:
                self.tick_sensor()
            for n, cob, ttype, entries in self.tpdos:
                if ttype is None or ttype > 240:
                    continue    # 254/255: event-driven (event timer 0 here: never on SYNC)
                payload = self.pack_tpdo(entries)
                if ttype == 0:
                    if self.tx_last.get(n) == payload:
                        continue
                elif self.sync_count % ttype:
                    continue
                self.tx_last[n] = payload
                self.send(cob, payload)


class _Ignore(Exception):
    """Raised by a write callback to accept a write without storing it (a valve in local
    mode that ignores 0x6042)."""


def _patch_local_node():
    """LocalNode.set_data runs the write callbacks, then stores; _Ignore skips the store."""
    orig = canopen.LocalNode.set_data

    def set_data(self, index, subindex, data, check_writable=False):
        try:
            orig(self, index, subindex, data, check_writable)
        except _Ignore:
            pass
    canopen.LocalNode.set_data = set_data


_patch_local_node()


def set_filters(net, cobs):
    """Receive only these 11-bit COB-IDs on this network's bus (a no-op where the
    interface has no kernel filters)."""
    try:
        net.bus.set_filters([{"can_id": c, "can_mask": 0x7FF, "extended": False} for c in sorted(cobs)])
    except Exception as e:
        log(f"filters not set: {e}")


# --- the deployment ------------------------------------------------------------------------
def load_deployment(path):
    with open(path, "rb") as f:
        d = tomllib.load(f)
    can = d["can"]
    dep = {"dir": os.path.dirname(os.path.abspath(path)), "buses": {}, "nodes": can["node"],
           "actuators": can.get("actuator", []), "io_node": None, "io_inputs": (0x6000, 1)}
    for b in can["bus"]:
        dep["buses"][b["name"]] = b["interface"]
    io = can.get("io")
    if io:
        dep["io_node"] = io["node"]
        dep["io_inputs"] = (io["inputs"]["object"], io["inputs"].get("sub", 0))
    return dep


def assign_roles(devices, dep, plant):
    by_name = {d.name: d for d in devices}
    for a in dep["actuators"]:
        act = a["name"]
        plant.add(act)
        v = by_name.get(a["valve"])
        if v:
            v.actuator = act
            sp = a.get("spool", {})
            v.spool_fs = float(sp.get("full_scale", 16384))
        for what in ("position", "pressure_a", "pressure_b", "spool_actual"):
            s = a.get(what)
            if not s:
                continue
            d = by_name.get(s.get("node", a["valve"]))
            if d is None:
                continue
            d.roles[(s["object"], s.get("sub", 0))] = (what, act, float(s.get("scale", 1.0)),
                                                      float(s.get("offset", 0.0)), s.get("type", "i16"))


class Farm:
    """All nodes of the deployment on their buses."""

    def __init__(self, dep):
        self.dep = dep
        self.nets = {}
        self.devices = []

    def setup(self, opts):
        self.down()
        plant = Plant()
        for bus, iface in self.dep["buses"].items():
            net = canopen.Network()
            net.connect(interface=IFACE, channel=iface, receive_own_messages=False)
            self.nets[bus] = net
        t0 = time.monotonic()
        for cfg in self.dep["nodes"]:
            d = Device(self.nets[cfg["bus"]], cfg, opts, plant, self.dep)
            d.attach()
            self.devices.append(d)
        # Kernel filters: each bus's socket receives only what its nodes listen to (NMT,
        # SYNC, their SDO requests and RPDOs, the heartbeats they consume), not the other
        # nodes' heartbeats and TPDOs: received frames cost the Python process most of
        # its time under emulation.
        for bus, net in self.nets.items():
            cobs = {0x000, 0x080}
            for d in self.devices:
                if d.net is net:
                    d.filters = cobs
                    cobs.add(0x600 + d.id)
                    cobs.update(0x200 + 0x100 * n + d.id for n in range(4))
            set_filters(net, cobs)
        assign_roles(self.devices, self.dep, plant)
        for d in self.devices:
            d.tick_sensor() if d.profile != "cia408" else d.update_status()
        return time.monotonic() - t0

    def boot(self):
        for d in self.devices:
            d.boot()

    def down(self):
        for d in self.devices:
            d.detach()
        self.devices = []
        for net in self.nets.values():
            try:
                net.disconnect()
            except Exception:
                pass
        self.nets = {}


def parse_options(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--deployment", required=False)
    p.add_argument("--ctl")
    p.add_argument("--vendor-id", action="append", default=[])
    p.add_argument("--drop-object", action="append", default=[])
    p.add_argument("--eds", action="append", default=[])
    p.add_argument("--capacity", action="append", default=[])
    p.add_argument("--local-mode", action="append", default=[])
    p.add_argument("--fault", action="append", default=[])
    p.add_argument("--verbose", action="store_true")
    a = p.parse_args(argv)

    def pairs(lst):
        out = []
        for s in lst:
            k, sep, v = s.partition("=")
            if not sep:
                p.error(f"expected NODE=VALUE, got {s!r}")
            out.append((k, v))
        return out
    a.vendor = {k: parse_int(v) for k, v in pairs(a.vendor_id)}
    a.drop = {}
    for k, v in pairs(a.drop_object):
        a.drop.setdefault(k, []).append(parse_int(v))
    a.eds = dict(pairs(a.eds))
    a.capacity = {k: int(v) for k, v in pairs(a.capacity)}
    a.local = {}
    for k, v in pairs(a.local_mode):
        if v not in ("abort", "ignore"):
            p.error(f"--local-mode {k}={v}: allowed abort, ignore")
        a.local[k] = v
    faults, a.fault = a.fault, {}
    for k, v in pairs(faults):
        parts = v.split(":")
        final = parts[2] if len(parts) > 2 else "hold"
        if len(parts) < 2 or final not in ("hold", "disabled"):
            p.error(f"--fault {k}={v}: expected SECONDS:CODE[:hold|disabled]")
        a.fault[k] = {"after": float(parts[0]), "code": parse_int(parts[1]), "final": final}
    return a


def main():
    opts = parse_options(sys.argv[1:])
    if not opts.deployment:
        sys.exit("nodes.py: --deployment is required")
    dep = load_deployment(opts.deployment)
    farm = Farm(dep)
    if not opts.ctl:
        took = farm.setup(opts)
        log(f"ready default ({len(farm.devices)} nodes built in {took:.1f} s)")
        farm.boot()
        log("booted")
        stop = threading.Event()
        import signal
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
        signal.signal(signal.SIGINT, lambda *_: stop.set())
        while not stop.wait(0.5):
            pass
        farm.down()
        return
    if not os.path.exists(opts.ctl):
        os.mkfifo(opts.ctl)
    log("listening")
    while True:
        with open(opts.ctl) as f:
            while True:
                line = f.readline()
                if not line:
                    break
                words = line.split()
                if not words:
                    continue
                cmd = words[0]
                try:
                    if cmd == "setup":
                        name = words[1] if len(words) > 1 else "default"
                        o = parse_options(["--deployment", opts.deployment] + words[2:]
                                          + (["--verbose"] if opts.verbose else []))
                        took = farm.setup(o)
                        log(f"ready {name} ({len(farm.devices)} nodes built in {took:.1f} s)")
                    elif cmd == "boot":
                        farm.boot()
                        log("booted")
                    elif cmd == "down":
                        farm.down()
                        log("down")
                    elif cmd == "quit":
                        farm.down()
                        log("quit")
                        return
                    else:
                        log(f"unknown command {cmd}")
                except SystemExit:
                    log(f"error: bad options in {line.strip()!r}")
                except Exception as e:
                    log(f"error: {type(e).__name__}: {e}")


if __name__ == "__main__":
    main()
