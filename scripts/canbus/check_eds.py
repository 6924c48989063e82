"""Loads the shipped EDS files with python-canopen and checks them against the shipped DBC:
identity objects, relative PDO COB-IDs (each checked PDO's default COB-ID is the DBC message's
identifier for the node id it is loaded with), every default mapping entry names an object of
the EDS with its bit length, and each PDO's mapped length is the DBC message's length.
Usage: check_eds.py INTEROP_DIR. Prints 'N passed, N failed'; exit 1 on any failure."""
import pathlib
import sys

import canopen
import cantools

interop = pathlib.Path(sys.argv[1])
db = cantools.database.load_file(interop / "shaketable.dbc")
by_name = {m.name: m for m in db.messages}
passed = failed = 0


def check(ok, what):
    global passed, failed
    print(f"eds: {'ok  ' if ok else 'FAIL'} {what}")
    if ok:
        passed += 1
    else:
        failed += 1


BITS = {0x2: 8, 0x3: 16, 0x4: 32, 0x5: 8, 0x6: 16, 0x7: 32}
# (file, node id used to load it, product code, DBC name prefix, {(dir, pdo): DBC message})
NODES = [
    ("valve-drive.eds", 1, 0x408, "S1", {("rx", 0): "S1_Command", ("tx", 0): "S1_Feedback"}),
    # TPDO2 (0x1801/0x1A01): the sensor accelerations (angular accelerations, specimen channels).
    ("sensor-io.eds", 16, 0x401, "IO", {("rx", 0): "IO_Command", ("tx", 0): "IO_Feedback",
                                        ("tx", 1): "IO_AccelFeedback"}),
]
for file, node_id, product, prefix, pdos in NODES:
    od = canopen.import_od(str(interop / file), node_id)
    check(len(od) > 10, f"{file}: loaded, {len(od)} objects")
    ident = od[0x1018]
    check(ident[1].default == 0x00535442 and ident[2].default == product,
          f"{file}: identity vendor 0x{ident[1].default:08X}, product 0x{ident[2].default:X}")
    check(od[0x1400][1].default == 0x80000200 + node_id and od[0x1800][1].default == 0x80000180 + node_id,
          f"{file}: PDO COB-IDs relative to the node id (disabled until commissioned)")
    for (d, n), msg in pdos.items():
        # Pre-defined connection set: RPDOn at 0x200 + 0x100·(n-1), TPDOn at 0x180 + 0x100·(n-1).
        ci = (0x1400 if d == "rx" else 0x1800) + n
        cob = od[ci][1].default
        want = (0x200 if d == "rx" else 0x180) + 0x100 * n + node_id
        check(cob & 0x7FF == want == by_name[msg].frame_id,
              f"{file}: 0x{ci:04X} COB-ID 0x{cob & 0x7FF:03X} (disabled: {bool(cob & 0x80000000)}) = DBC {msg} "
              f"(0x{by_name[msg].frame_id:03X})")
        mi = (0x1600 if d == "rx" else 0x1A00) + n
        count = od[mi][0].default
        total = 0
        ok = count > 0
        for s in range(1, count + 1):
            e = od[mi][s].default
            index, sub, bits = e >> 16, (e >> 8) & 0xFF, e & 0xFF
            total += bits
            if index <= 0x7:  # dummy entries (DummyUsage)
                continue
            try:
                obj = od[index]
                var = obj if isinstance(obj, canopen.objectdictionary.Variable) else obj[sub]
                ok &= BITS.get(var.data_type) == bits and var.pdo_mappable
            except KeyError:
                ok = False
        check(ok and total // 8 == by_name[msg].length,
              f"{file}: 0x{mi:04X} maps {count} objects, {total // 8} bytes = DBC {msg} ({by_name[msg].length})")
print(f"eds: {passed} passed, {failed} failed")
sys.exit(1 if failed else 0)
