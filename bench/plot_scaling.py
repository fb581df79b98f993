#!/usr/bin/python3
"""Plots whole-run wall time against N on log-log axes from the Markdown tables that
bench/scaling.py prints (one or more files, each with one or more series), with the growth
exponent of each series, an N^1.15 guide (issue 3's target) from each series' first point,
and N log N and N^2 guides; a single series also shows its two phases.
Usage: bench/plot_scaling.py TABLE.md [TABLE.md ...] --out scaling.png"""
import argparse, math, os, re, sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt


def series_of(path):
    """The series in a file that bench/scaling.py wrote: [(nu, rows, machine)], one per table
    (its ν from the "Series ν = …" line before it, or in a table of an older scaling.py from
    the last --packing-fraction named before it). Each table's header says which column is the
    whole process's time ("process s"; older tables without it: "total s")."""
    series = []
    machine = None
    nu = None
    rows = None
    whole = 3
    for line in open(path):
        if line.startswith("Machine:") and machine is None:
            machine = line.split(":", 1)[1].strip()
        m = re.match(r"Series ν = ([0-9.eE+-]+)", line) or re.search(r"--packing-fraction ([0-9.]+)", line)
        if m:
            nu = float(m.group(1))
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0] == "N":  # a table's header: a new series
            whole = next((cells.index(name) for name in ("process s", "total s") if name in cells), 3)
            rows = []
            series.append((nu, rows))
            continue
        if rows is not None and len(cells) > whole and cells[0].isdigit():
            rows.append((int(cells[0]), float(cells[1]), float(cells[2]), float(cells[whole])))
        elif not line.lstrip().startswith("|"):
            rows = None  # the table has ended
    return [(nu, rows, machine) for nu, rows in series if rows]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("tables", nargs="+", help="Markdown files holding a table that bench/scaling.py printed")
    p.add_argument("--out", required=True, help="the PNG to write (drawn beside it, then renamed over it)")
    a = p.parse_args()
    tables = []
    for path in a.tables:
        try:
            found = series_of(path)
        except (OSError, UnicodeDecodeError) as e:
            p.error("%s: %s" % (path, getattr(e, "strerror", None) or e))
        except ValueError:
            p.error("%s: a row of the table that is not numbers" % path)
        if not found:
            p.error("%s: no table of bench/scaling.py in it (rows starting with N)" % path)
        tables.extend(found)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for k, (nu, rows, _) in enumerate(tables):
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
    machines = {m for _, _, m in tables if m}
    ax.set_title("fractal-ed simulate, whole run" + (" (%s)" % machines.pop()[:60] if len(machines) == 1 else ""),
                 fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    temporary = "%s.tmp.%d" % (a.out, os.getpid())
    try:
        fig.savefig(temporary, dpi=120, format="png")
        os.replace(temporary, a.out)
    except OSError as e:
        print("plot_scaling.py: error: cannot write %s: %s" % (a.out, e.strerror), file=sys.stderr)
        sys.exit(2)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)


if __name__ == "__main__":
    main()
