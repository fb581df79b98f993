#!/usr/bin/python3
"""Plots whole-run wall time against N on log-log axes from the Markdown tables that
bench/scaling.py prints (one or more files), with N log N and N^2 guides.
Usage: bench/plot_scaling.py TABLE.md [TABLE.md ...] --out scaling.png"""
import argparse, math, re

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt


def rows_of(path):
    nu = None
    rows = []
    whole = 3  # the column plotted as the run's time: "process s" (the whole process) when present
    for line in open(path):
        m = re.search(r"--packing-fraction ([0-9.]+)", line)
        if m and nu is None:
            nu = float(m.group(1))
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if "process s" in cells:
            whole = cells.index("process s")
        if len(cells) > whole and cells[0].isdigit():
            rows.append((int(cells[0]), float(cells[1]), float(cells[2]), float(cells[whole])))
    return nu, rows


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("tables", nargs="+")
    p.add_argument("--out", default="bench/scaling.png")
    a = p.parse_args()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for path in a.tables:
        nu, rows = rows_of(path)
        if not rows:
            continue
        n = [r[0] for r in rows]
        ax.loglog(n, [r[3] for r in rows], "o-", label=f"whole run, ν = {nu}")
        if len(rows) > 1:
            ax.loglog(n, [r[1] for r in rows], "s--", alpha=0.6, label=f"thermalize, ν = {nu}")
            ax.loglog(n, [r[2] for r in rows], "^--", alpha=0.6, label=f"aggregate, ν = {nu}")
            n0, t0 = rows[0][0], rows[0][3]
            ax.loglog(n, [t0 * (x / n0) * math.log(x) / math.log(n0) for x in n], "k:", label="∝ N log N")
            ax.loglog(n, [t0 * (x / n0) ** 2 for x in n], "k-.", alpha=0.4, label="∝ N²")
    ax.set_xlabel("particles N")
    ax.set_ylabel("wall time [s]")
    ax.set_title("fractal-ed simulate, whole run (2-core machine)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)


if __name__ == "__main__":
    main()
