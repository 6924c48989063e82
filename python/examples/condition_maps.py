"""Fig. 6 of Jeon et al.: the condition number of J over the position workspace at heave
+200 mm and over the orientation workspace at yaw 3 deg, as contour plots.
Writes ``condition_maps.png`` and one CSV per map.

    python examples/condition_maps.py [--out DIR] [--n 61] [--table TABLE.toml]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import shaketable as st  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out"))
    ap.add_argument("--n", type=int, default=61, help="grid points per side")
    ap.add_argument("--table", type=Path, help="table TOML (default: the reference table)")
    args = ap.parse_args()
    table = st.Table.from_toml(args.table) if args.table else st.Table.reference()
    args.out.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), constrained_layout=True)
    maps = [
        ("position", 1000.0, "x [mm]", "y [mm]", "position workspace, heave z = +200 mm"),
        ("orientation", np.degrees(1.0), "roll [deg]", "pitch [deg]", "orientation workspace, yaw = 3 deg"),
    ]
    for ax, (kind, scale, xl, yl, title) in zip(axes, maps):
        u, v, lam = table.condition_map(kind, n=args.n)
        cs = ax.contourf(u * scale, v * scale, lam, levels=14, cmap="viridis")
        ax.contour(u * scale, v * scale, lam, levels=14, colors="k", linewidths=0.4)
        fig.colorbar(cs, ax=ax, label="condition number λ")
        ax.set(xlabel=xl, ylabel=yl, title=title, aspect="equal")
        uu, vv = np.meshgrid(u, v)
        np.savetxt(
            args.out / f"condition_{kind}.csv",
            np.column_stack([uu.ravel(), vv.ravel(), lam.ravel()]),
            delimiter=",",
            header=f"{'x,y' if kind == 'position' else 'roll,pitch'},lambda (m or rad)",
            comments="",
        )
        feasible = np.isfinite(lam)
        print(
            f"{kind:<12} λ over {feasible.sum()}/{lam.size} feasible points: "
            f"{np.nanmin(lam):.3f} .. {np.nanmax(lam):.3f}"
        )
    fig.suptitle(f"Fig. 6: condition number of J, {table.name}", fontsize=9)
    path = args.out / "condition_maps.png"
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
