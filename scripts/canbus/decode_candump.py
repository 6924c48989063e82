"""Decodes a `candump -L` log with cantools and the shipped DBC (generated from the Rust
layouts): every frame whose id the DBC describes must decode with the DBC's length and frame
format (CAN FD or classic), every signal within the DBC's range, and every cyclic message
(command and feedback of each node) must appear. Prints a summary and 'N passed, N failed'.
Exit 1 on any failure."""
import collections
import re
import sys

import cantools

log, dbc = sys.argv[1], sys.argv[2]
db = cantools.database.load_file(dbc)
ids = {m.frame_id: m for m in db.messages}
line_re = re.compile(r"^\((\d+\.\d+)\)\s+(\S+)\s+([0-9A-Fa-f]{3,8})(##?)([0-9A-Fa-f]*)\s*$")
ok = bad = other = fd = 0
per = collections.Counter()
first_err = None
for raw in open(log, errors="replace"):
    m = line_re.match(raw.strip())
    if not m:
        continue
    can_id = int(m.group(3), 16)
    data = m.group(5)
    if m.group(4) == "##":
        fd += 1
        data = data[1:]  # the flags nibble
    payload = bytes.fromhex(data)
    msg = ids.get(can_id)
    if msg is None:
        other += 1
        continue
    try:
        if len(payload) != msg.length:
            raise ValueError(f"length {len(payload)} != {msg.length}")
        if (m.group(4) == "##") != bool(msg.is_fd):
            raise ValueError(f"frame format {'FD' if m.group(4) == '##' else 'classic'}, DBC says otherwise")
        values = msg.decode(payload, decode_choices=False)
        for sig in msg.signals:
            v = values[sig.name]
            if sig.minimum is not None and not (sig.minimum - 1e-9 <= v <= sig.maximum + 1e-9):
                raise ValueError(f"{sig.name} = {v} outside [{sig.minimum}, {sig.maximum}]")
        ok += 1
        per[msg.name] += 1
    except Exception as e:  # noqa: BLE001 - any decode failure counts
        bad += 1
        first_err = first_err or f"{raw.strip()}: {e}"
print(f"cantools: {len(db.messages)} messages in {dbc}")
print(f"cantools: {ok + bad} frames with DBC ids ({fd} CAN FD in the log), {other} other (SYNC, SDO, NMT)")
for name, n in sorted(per.items()):
    print(f"cantools:   {name:<20} {n}")
if first_err:
    print(f"cantools: first failure: {first_err}")
if ok == 0:
    bad += 1
    print("cantools: no frame decoded")
for msg in db.messages:
    if msg.name.endswith(("_Command", "_Feedback")) and per[msg.name] == 0:
        bad += 1
        print(f"cantools: cyclic message {msg.name} never seen")
print(f"cantools: {ok} passed, {bad} failed")
sys.exit(1 if bad else 0)
