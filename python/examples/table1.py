"""Table 1 of Jeon et al.: the allowable maximum displacement per axis, computed beside the
paper's values, with the limit that ends each side. Writes ``table1.csv``.

    python examples/table1.py [--out DIR] [--table TABLE.toml]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

import shaketable as st

AXES = ("x", "y", "z", "roll", "pitch", "yaw")
DIRECTIONS = ("Longitudinal", "Lateral", "Heave", "Roll", "Pitch", "Yaw")
#: Table 1 of the paper, in mm and deg.
PAPER = np.array([[-250, 250], [-250, 250], [-500, 500], [-5, 5], [-5, 5], [-10, 10]], dtype=float)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out"))
    ap.add_argument("--table", type=Path, help="table TOML (default: the reference table)")
    args = ap.parse_args()
    table = st.Table.from_toml(args.table) if args.table else st.Table.reference()
    reach, limited_by = table.workspace_reach()
    shown = reach.copy()
    shown[:3] *= 1000.0
    shown[3:] = np.degrees(shown[3:])
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "table1.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["axis", "unit", "min", "paper_min", "min_limited_by", "max", "paper_max", "max_limited_by"])
        for i, axis in enumerate(AXES):
            unit = "mm" if i < 3 else "deg"
            w.writerow([
                axis, unit, f"{shown[i, 0]:.3f}", PAPER[i, 0], limited_by[i][0],
                f"{shown[i, 1]:.3f}", PAPER[i, 1], limited_by[i][1],
            ])
    print(f"Table 1 of {table.name!r}: reach from home, other coordinates at home")
    print(f"{'direction':<16}{'unit':>5}{'min':>10}{'paper':>8}  {'limited by':<18}{'max':>10}{'paper':>8}  limited by")
    for i, axis in enumerate(AXES):
        unit = "mm" if i < 3 else "deg"
        print(
            f"{DIRECTIONS[i] + ' (' + axis + ')':<16}{unit:>5}{shown[i, 0]:>10.2f}{PAPER[i, 0]:>8.0f}  "
            f"{limited_by[i][0]:<18}{shown[i, 1]:>10.2f}{PAPER[i, 1]:>8.0f}  {limited_by[i][1]}"
        )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
