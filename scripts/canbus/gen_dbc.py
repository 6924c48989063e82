"""Writes crates/canbus/interop/shaketable.dbc: every cyclic message of the default deployment
(spool mode, CAN FD), layouts as in crates/canbus/src/profile.rs and docs/can-protocol.md."""
import sys

DRIVES = [("S1", 1), ("S2", 2), ("S3", 3), ("T1", 4), ("T2", 5), ("T3", 6)]
IO = ("IO", 16)


def sig(name, start, bits, signed=False, scale=1, unit="", lo=None, hi=None):
    if lo is None:
        lo = -(2 ** (bits - 1)) * scale if signed else 0
    if hi is None:
        hi = (2 ** (bits - 1) - 1) * scale if signed else (2**bits - 1) * scale
    return f' SG_ {name} : {start}|{bits}@1{"-" if signed else "+"} ({scale:g},0) [{lo:g}|{hi:g}] "{unit}" Vector__XXX'


out = ['VERSION ""', "", "NS_ :", "", "BS_:", "", "BU_: Controller " + " ".join(n for n, _ in DRIVES) + " IO", ""]
fd_ids = []
for name, nid in DRIVES:
    out.append(f"BO_ {0x200 + nid} {name}_Command: 8 Controller")
    out += [sig("ControlWord", 0, 16), sig("Seq", 16, 8), sig("Spool", 32, 16, True, 1 / 16384 * 100, "%", -100, 100), ""]
    fd_ids.append(0x200 + nid)
    out.append(f"BO_ {0x180 + nid} {name}_Feedback: 16 {name}")
    out += [
        sig("StatusState", 0, 4), sig("StatusWarning", 8, 1), sig("StatusLimited", 9, 1), sig("StatusPressureOk", 10, 1),
        sig("Seq", 16, 8), sig("Position", 32, 32, True, 1e-7, "m"),
        sig("PressureA", 64, 16, False, 0.01, "bar"), sig("PressureB", 80, 16, False, 0.01, "bar"), sig("Faults", 96, 16), "",
    ]
    fd_ids.append(0x180 + nid)
    out.append(f"BO_ {0x700 + nid} {name}_Heartbeat: 1 {name}")
    out += [sig("NmtState", 0, 8), ""]
    out.append(f"BO_ {0x80 + nid} {name}_Emcy: 8 {name}")
    out += [sig("ErrorCode", 0, 16), sig("ErrorRegister", 16, 8), sig("Faults", 24, 16), sig("DriveState", 40, 8), ""]
name, nid = IO
out.append(f"BO_ {0x200 + nid} IO_Command: 2 Controller")
out += [sig("Seq", 0, 8), sig("LowPressureStage", 8, 1), sig("HighPressureStage", 9, 1), sig("DumpValveClosed", 10, 1), ""]
fd_ids.append(0x200 + nid)
out.append(f"BO_ {0x180 + nid} IO_Feedback: 32 IO")
out += [sig("Seq", 0, 8), sig("EstopChainClosed", 8, 1), sig("HpuReady", 9, 1), sig("HpuPressureOk", 10, 1), sig("HpuFault", 11, 1)]
for i, ax in enumerate("XYZ"):
    out.append(sig(f"Accel{ax}", 16 + 16 * i, 16, True, 0.00980665, "m/s2"))
for i, p in enumerate(["PoseX", "PoseY", "PoseZ", "PoseRoll", "PosePitch", "PoseYaw"]):
    out.append(sig(p, 64 + 32 * i, 32, True, 1e-6, "m" if i < 3 else "rad"))
out.append("")
fd_ids.append(0x180 + nid)
out.append(f"BO_ {0x700 + nid} IO_Heartbeat: 1 IO")
out += [sig("NmtState", 0, 8), ""]
out.append("BO_ 1919 Controller_Heartbeat: 1 Controller")
out += [sig("NmtState", 0, 8), ""]
out.append('BA_DEF_ BO_ "VFrameFormat" ENUM "StandardCAN","ExtendedCAN","reserved","J1939PG","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","StandardCAN_FD","ExtendedCAN_FD";')
out.append('BA_DEF_DEF_ "VFrameFormat" "StandardCAN";')
for i in fd_ids:
    out.append(f'BA_ "VFrameFormat" BO_ {i} 14;')
open(sys.argv[1] if len(sys.argv) > 1 else "crates/canbus/interop/shaketable.dbc", "w").write("\n".join(out) + "\n")
