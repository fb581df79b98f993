#!/usr/bin/python3
"""Plots whole-run wall time against N on log-log axes from the Markdown tables that
bench/scaling.py prints (one or more files, one series each), with the growth exponent of each
series, an N^1.15 guide (issue 3's target) from each series' first point, and N log N and N^2
guides; a single series also shows its two phases.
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
    tables = [t for t in (rows_of(path) for path in a.tables) if t[1]]
    for k, (nu, rows) in enumerate(tables):
        n = [r[0] for r in rows]
        n0, t0 = rows[0][0], rows[0][3]
        # Growth exponent of the whole run between the first and last sizes.
        growth = math.log(rows[-1][3] / t0) / math.log(n[-1] / n0) if len(rows) > 1 else float("nan")
        line, = ax.loglog(n, [r[3] for r in rows], "o-", label=f"whole run, ν = {nu} (N^{growth:.2f})")
        if len(rows) < 2:
            continue
        if len(tables) == 1:  # one series: its phases too
            ax.loglog(n, [r[1] for r in rows], "s--", alpha=0.6, label=f"thermalize, ν = {nu}")
            ax.loglog(n, [r[2] for r in rows], "^--", alpha=0.6, label=f"aggregate, ν = {nu}")
        # Guides from each series' smallest run: the N^1.15 target; N log N and N^2 once.
        ax.loglog(n, [t0 * (x / n0) ** 1.15 for x in n], ":", color=line.get_color(), alpha=0.7,
                  label="∝ N^1.15 (target), from each first point" if k == 0 else None)
        if k == 0:
            ax.loglog(n, [t0 * (x / n0) * math.log(x) / math.log(n0) for x in n], "k:", alpha=0.5, label="∝ N log N")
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
