"""Speed against accuracy, for tools/paper-figures: what each digit of d_f costs in wall time, and
how accurate and how costly the contact-time solver is (naive against stable formula).

paper-figures calls run(); it returns the markdown lines of the RESULTS.md section and writes
  speed_accuracy.png          (a) wall time per run against the seed-to-seed spread of d_f and the
                              difference from the largest-N value, (b) d_f against N, (c, d) the
                              contact-time solver's relative error against 1 - b, naive and stable
  speed_accuracy.csv          one row per N: wall time, d_f over seeds, spread, difference
  contact_time_accuracy.csv   one row per solver sample (bench/contact_time_accuracy)
  contact_time_cost.csv       ns per call of each formula
The runs are dilute (nu = 0.0078) scenes of N = 10^3, 3·10^3, 10^4, ... up to --particles with
paper-figures' seeds and run directories, so the largest one is the density sweep's run, reused.
"""
import csv
import json
import math
import os
import subprocess
import sys
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import ticker  # noqa: E402

NU = 0.0078
SMALLEST = 1000
ERROR_FLOOR = 1e-18   # relative errors of exactly 0 are drawn here on the log axis
MISSED = 1.0          # a contact the formula reports as a miss is drawn at this relative error


def particle_counts(largest):
    """10^3, 3·10^3, 10^4, 3·10^4, ... below `largest`, then `largest` itself."""
    counts, k = [], 0
    while True:
        n = int(round(SMALLEST * (10 ** (k // 2)) * (3 if k % 2 else 1)))
        if n >= largest:
            break
        counts.append(n)
        k += 1
    return counts + [largest]


def solver_program(binary):
    """bench/contact_time_accuracy of the build that holds `binary` (build/<preset>/fractal-ed)."""
    path = os.path.join(os.path.dirname(binary), "bench", "contact_time_accuracy")
    return path if os.access(path, os.X_OK) else None


def _write_csv(path, header, rows):
    with open(path + ".tmp", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    os.replace(path + ".tmp", path)


def save_figure(fig, path, dpi):
    """Saves fig as PNG beside path and renames it over path, so that an interrupted or failed
    save (Ctrl-C, a full disk) never leaves a half-written figure; closes fig."""
    temporary = "%s.tmp.%d" % (path, os.getpid())
    try:
        fig.savefig(temporary, dpi=dpi, format="png")
        os.replace(temporary, path)
    finally:
        plt.close(fig)
        if os.path.exists(temporary):
            os.remove(temporary)


def _read_rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


# ---------------------------------------------------------------------------------------
# d_f against cost


def sweep(out, runner, parallel, largest, seeds, log):
    runs = os.path.join(out, "runs")
    counts = particle_counts(largest)
    log("speed-accuracy: N = %s, nu = %g, %d seeds" % (", ".join(str(n) for n in counts), NU, seeds))

    def run_scene(particles, seed):
        # Same directory names as paper-figures' density sweep: its largest-N runs are used as they
        # are (not through runner.simulate, which would count them as reused a second time).
        d = os.path.join(runs, "N%d_nu%g_seed%d" % (particles, NU, seed))
        if particles != largest or not os.path.exists(os.path.join(d, "summary.json")):
            d = runner.simulate(d, particles, NU, seed)
        analysis = runner.analyze(d)
        with open(os.path.join(d, "summary.json")) as f:
            summary = json.load(f)
        fd = analysis["fractal_dimension"]
        return float(summary["wall_seconds"]["total"]), float(fd["d_f"]), float(fd["error"])

    jobs = [(run_scene, (n, s)) for n in counts for s in range(1, seeds + 1)]
    results = parallel(jobs)
    rows = []
    for i, n in enumerate(counts):
        per_seed = results[i * seeds:(i + 1) * seeds]
        wall = np.array([r[0] for r in per_seed])
        d_f = np.array([r[1] for r in per_seed])
        fit_error = np.array([r[2] for r in per_seed])
        std = float(np.std(d_f, ddof=1)) if seeds > 1 else float("nan")
        rows.append({"particles": n, "seeds": seeds, "wall_seconds_mean": float(np.mean(wall)),
                     "wall_seconds_std": float(np.std(wall, ddof=1)) if seeds > 1 else float("nan"),
                     "d_f_mean": float(np.mean(d_f)), "d_f_std": std, "d_f_sem": std / math.sqrt(seeds),
                     "fit_error_mean": float(np.mean(fit_error)),
                     "d_f_seeds": ";".join("%.6f" % x for x in d_f)})
    top = rows[-1]
    for r in rows:
        r["d_f_abs_diff_from_largest"] = abs(r["d_f_mean"] - top["d_f_mean"])
        # Standard error of that difference, both means over independent seeds.
        r["d_f_diff_sem"] = math.sqrt(r["d_f_sem"] ** 2 + top["d_f_sem"] ** 2) if r is not top else 0.0
    keys = ["particles", "seeds", "wall_seconds_mean", "wall_seconds_std", "d_f_mean", "d_f_std", "d_f_sem",
            "d_f_abs_diff_from_largest", "d_f_diff_sem", "fit_error_mean", "d_f_seeds"]
    _write_csv(os.path.join(out, "speed_accuracy.csv"), keys,
               [[("%.6g" % r[k]) if isinstance(r[k], float) else r[k] for k in keys] for r in rows])
    return rows


def _cost_of_a_digit(rows):
    """Least-squares exponent alpha of seed spread against wall time, log-log (spread ∝ wall^-alpha),
    and its standard error; None with fewer than four usable sizes."""
    pts = [(r["wall_seconds_mean"], r["d_f_std"]) for r in rows
           if r["wall_seconds_mean"] > 0 and r["d_f_std"] > 0 and not math.isnan(r["d_f_std"])]
    if len(pts) < 4:
        return None
    coefficients, covariance = np.polyfit(np.log10([p[0] for p in pts]), np.log10([p[1] for p in pts]), 1, cov=True)
    return -float(coefficients[0]), math.sqrt(float(covariance[0][0]))


def draw_sweep(ax_cost, ax_df, rows, seeds):
    wall = np.array([r["wall_seconds_mean"] for r in rows])
    std = np.array([r["d_f_std"] for r in rows])
    sem = np.array([r["d_f_sem"] for r in rows])
    diff = np.array([r["d_f_abs_diff_from_largest"] for r in rows])
    diff_sem = np.array([r["d_f_diff_sem"] for r in rows])
    fit = np.array([r["fit_error_mean"] for r in rows])
    n = [r["particles"] for r in rows]
    if seeds > 1:
        ax_cost.loglog(wall, std, "o-", color="C0", ms=6, label="seed-to-seed std of d_f (%d seeds)" % seeds)
        ax_cost.loglog(wall, sem, "s--", color="C0", ms=4, mfc="white", alpha=0.8,
                       label="standard error of the mean, std/√%d" % seeds)
    keep = diff > 0
    if keep.any():
        ax_cost.errorbar(wall[keep], diff[keep], yerr=diff_sem[keep] if seeds > 1 else None, fmt="D-", color="C3",
                         ms=5, capsize=3, label="|d_f(N) − d_f(N = %d)|, means over seeds (bars: s.e.)" % n[-1])
    ax_cost.loglog(wall, fit, "^:", color="0.4", ms=5, label="within-run fit error of d_f (over r), mean")
    for i, (x, y, count) in enumerate(zip(wall, std if seeds > 1 else fit, n)):
        last = i == len(n) - 1  # label the rightmost point on its left, inside the axes
        ax_cost.annotate("N = %s" % _pretty(count), (x, y), textcoords="offset points", xytext=(-6 if last else 6, 6),
                         ha="right" if last else "left", fontsize=8.5)
    ax_cost.set_xscale("log")
    ax_cost.set_yscale("log")
    ax_cost.set_xlabel("wall time per run [s] (summary.json wall_seconds.total, mean over seeds)", fontsize=10)
    ax_cost.set_ylabel("uncertainty of d_f (dimensionless)", fontsize=10)
    ax_cost.set_title("(a) what a digit of d_f costs: ν = %g, N = %s … %s" % (NU, _pretty(n[0]), _pretty(n[-1])),
                      fontsize=11)
    for axis in (ax_cost.xaxis, ax_cost.yaxis):  # plain numbers at 1, 2, 5 per decade: the range is small
        axis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
        axis.set_major_formatter(ticker.FormatStrFormatter("%g"))
        axis.set_minor_formatter(ticker.NullFormatter())
    shown = np.concatenate([v[np.isfinite(v) & (v > 0)] for v in (std, sem, diff, fit)])
    if len(shown):  # headroom above the points for the legend
        ax_cost.set_ylim(shown.min() / 1.6, shown.max() * 6)
    ax_cost.legend(fontsize=8, loc="upper center", ncol=2, framealpha=0.85)
    ax_cost.grid(alpha=0.3, which="both")

    d_f = np.array([r["d_f_mean"] for r in rows])
    ax_df.errorbar(n, d_f, yerr=np.nan_to_num(sem), fmt="o-", color="C0", ms=6, capsize=3,
                   label="ours, mean ± s.e. over %d seed%s" % (seeds, "" if seeds == 1 else "s"))
    for r in rows:
        vals = [float(v) for v in r["d_f_seeds"].split(";")]
        ax_df.plot([r["particles"]] * len(vals), vals, ".", color="C0", alpha=0.45, ms=5)
    ax_df.plot([], [], ".", color="C0", alpha=0.45, label="single seeds")
    ax_df.axhline(1.56, color="C3", ls="--", lw=1.2, label="paper, N = 10^6: 1.56 ± 0.01")
    ax_df.axhline(1.55, color="0.4", ls=":", lw=1.2, label="2D ballistic cluster-cluster: 1.55")
    low = float(np.nanmin(d_f - np.nan_to_num(sem)))
    high = float(np.nanmax(d_f + np.nan_to_num(sem)))
    ax_df.set_ylim(min(low, 1.5) - 0.03, max(high, 1.56) + 0.03)
    ax_df.set_xscale("log")
    ax_df.set_xlabel("number of particles N", fontsize=10)
    ax_df.set_ylabel("fractal dimension d_f", fontsize=10)
    ax_df.set_title("(b) d_f against N at ν = %g" % NU, fontsize=11)
    ax_df.legend(fontsize=8, loc="lower right")
    ax_df.grid(alpha=0.3, which="both")


def _pretty(n):
    exponent = int(math.floor(math.log10(n)))
    mantissa = n / 10 ** exponent
    if exponent >= 3 and abs(mantissa - round(mantissa)) < 1e-9:
        return ("10^%d" % exponent) if round(mantissa) == 1 else ("%d·10^%d" % (round(mantissa), exponent))
    return str(n)


# ---------------------------------------------------------------------------------------
# Contact-time solver


def solver(out, program, log):
    """Runs bench/contact_time_accuracy into OUTDIR; returns (samples, costs, its report lines)."""
    accuracy = os.path.join(out, "contact_time_accuracy.csv")
    cost = os.path.join(out, "contact_time_cost.csv")
    log("contact-time solver: %s" % program)
    result = subprocess.run([program, accuracy, cost], capture_output=True, text=True)
    if result.returncode != 0:
        sys.exit("paper-figures: error: %s failed (status %d): %s" % (program, result.returncode,
                                                                      result.stderr.strip()))
    samples = _read_rows(accuracy)
    costs = {(r["formula"], r["inputs"]): float(r["ns_per_call"]) for r in _read_rows(cost)}
    report = [line for line in result.stdout.splitlines() if line.startswith("reference:")]
    return samples, costs, report


def _solver_table(samples):
    """Per distance and formula: worst finite relative error, median, and missed contacts."""
    table = {}
    for formula in ("naive", "stable"):
        for d in sorted({float(s["distance"]) for s in samples}):
            errors = np.array([float(s["relative_error_" + formula]) for s in samples if float(s["distance"]) == d])
            finite = errors[np.isfinite(errors)]
            table[(formula, d)] = (float(finite.max()) if len(finite) else float("nan"),
                                   float(np.median(finite)) if len(finite) else float("nan"),
                                   int(np.sum(~np.isfinite(errors))), len(errors))
    return table


def draw_solver(axes, samples, costs):
    distances = sorted({float(s["distance"]) for s in samples})
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, len(distances)))
    bins = np.arange(-14.5, 0.26, 0.25)  # quarter decades of 1 - b
    for ax, formula, title in zip(axes, ("naive", "stable"),
                                  ("(c) naive: t = (−b − √(b² − ac)) / a",
                                   "(d) stable (engine): t = c / (−b + √(a − (r×u)²))")):
        for colour, d in zip(colours, distances):
            rows = [s for s in samples if float(s["distance"]) == d]
            gap = np.array([float(s["one_minus_b"]) for s in rows])
            err = np.array([float(s["relative_error_" + formula]) for s in rows])
            missed = ~np.isfinite(err)
            shown = np.where(missed, MISSED, np.maximum(err, ERROR_FLOOR))
            ax.loglog(gap[~missed], shown[~missed], ".", color=colour, ms=2.5, alpha=0.35)
            if missed.any():
                ax.loglog(gap[missed], shown[missed], "x", color=colour, ms=6, mew=1.5)
            # Worst error in each quarter decade of 1 - b (the line), over all orientations.
            index = np.digitize(np.log10(np.maximum(gap, 1e-300)), bins)
            xs, ys = [], []
            for k in np.unique(index):
                sel = (index == k) & ~missed
                if sel.any():
                    xs.append(10 ** (0.5 * (bins[max(k - 1, 0)] + bins[min(k, len(bins) - 1)])))
                    ys.append(shown[sel].max())
            ax.loglog(xs, ys, "-", color=colour, lw=1.6, label="distance %g d" % d)
        ax.plot([], [], ".-", color="0.4", ms=4, label="dots: samples; line: worst per ¼ decade")
        ax.plot([], [], "kx", ms=6, mew=1.5, label="contact missed (drawn at %g)" % MISSED)
        eps = np.finfo(float).eps / 2
        ax.axhline(eps, color="k", ls=":", lw=1, label="unit round-off 2^-53 ≈ 1.1e-16")
        ax.set_ylim(ERROR_FLOOR / 3, 5.0)
        ax.set_xlim(3e-16, 2.0)
        ax.invert_xaxis()
        ax.set_xlabel("1 − b (b = impact parameter [d]; 1 = head-on, → 0 grazing)", fontsize=10)
        ax.set_ylabel("relative error of the contact time", fontsize=10)
        ax.set_title("%s\ncost %.2g ns/call (random inputs), %.2g ns/call (all contacting)"
                     % (title, costs.get((formula, "random"), float("nan")),
                        costs.get((formula, "contacting"), float("nan"))), fontsize=10)
        ax.legend(fontsize=7.5, loc="lower right", ncol=2)
        ax.grid(alpha=0.3, which="both")


# ---------------------------------------------------------------------------------------


def run(out, runner, parallel, particles, seeds, binary, log, timings):
    """Makes speed_accuracy.png and its CSVs in `out`; returns the RESULTS.md section's lines."""
    t0 = time.monotonic()
    rows = sweep(out, runner, parallel, particles, seeds, log)
    timings["speed-accuracy sweep (%d runs)" % (len(rows) * seeds)] = time.monotonic() - t0

    t0 = time.monotonic()
    program = solver_program(binary)
    samples, costs, report = solver(out, program, log) if program else (None, {}, [])
    if program is None:
        log("contact-time solver: %s not found (build the bench programs: "
            "cmake --build --preset release); panels (c, d) left out" %
            os.path.join(os.path.dirname(binary), "bench", "contact_time_accuracy"))

    if samples:
        fig, axes = plt.subplots(2, 2, figsize=(14.5, 11.5))
        draw_sweep(axes[0][0], axes[0][1], rows, seeds)
        draw_solver(axes[1], samples, costs)
    else:
        fig, axes = plt.subplots(1, 2, figsize=(14.5, 5.8))
        draw_sweep(axes[0], axes[1], rows, seeds)
    fig.suptitle("Speed against accuracy: d_f (top) and the disk contact-time solver (bottom)" if samples else
                 "Speed against accuracy of d_f", fontsize=12.5)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    save_figure(fig, os.path.join(out, "speed_accuracy.png"), 110)
    timings["speed-accuracy solver + figure"] = time.monotonic() - t0
    return results_lines(rows, seeds, samples, costs, report, program is not None)


def results_lines(rows, seeds, samples, costs, report, have_solver):
    lines = ["", "## Speed against accuracy (speed_accuracy.png)", ""]
    top = rows[-1]
    lines.append("Dilute runs (ν = %g, seeds 1 … %d, the same run directories as the table above) at N = %s; wall "
                 "time is each run's summary.json `wall_seconds.total`. Spread = seed-to-seed standard deviation "
                 "of d_f; difference = |mean d_f(N) − mean d_f(N = %d)| with its standard error."
                 % (NU, seeds, ", ".join(str(r["particles"]) for r in rows), top["particles"]))
    lines.append("")
    lines.append("| N | wall s per run | d_f (mean ± s.e.) | seed-to-seed std | difference from N = %d "
                 "| within-run fit error |" % top["particles"])
    lines.append("|---|---|---|---|---|---|")
    for r in rows:
        lines.append("| %d | %.2f | %s | %s | %s | %.3f |" % (
            r["particles"], r["wall_seconds_mean"],
            ("%.3f ± %.3f" % (r["d_f_mean"], r["d_f_sem"])) if seeds > 1 else "%.3f" % r["d_f_mean"],
            "%.3f" % r["d_f_std"] if seeds > 1 else "n/a",
            "—" if r is top else ("%.3f ± %.3f" % (r["d_f_abs_diff_from_largest"], r["d_f_diff_sem"])
                                 if seeds > 1 else "%.3f" % r["d_f_abs_diff_from_largest"]),
            r["fit_error_mean"]))
    fit = _cost_of_a_digit(rows) if seeds >= 3 else None
    lines.append("")
    if fit is None:
        lines.append("Too few seeds or sizes (%d seeds, %d values of N; need 3 and 4) for a trend of the spread "
                     "against wall time." % (seeds, len(rows)))
    else:
        alpha, alpha_error = fit
        lines.append("A least-squares line through the spread against wall time (log-log) gives spread ∝ "
                     "wall^-α with α = %.2f ± %.2f; with %d seeds each spread is itself uncertain by about "
                     "1/√(2(K−1)) ≈ %.0f %%." % (alpha, alpha_error, seeds, 100 / math.sqrt(2 * (seeds - 1))))
        if alpha - 2 * alpha_error > 0:
            lines.append("So one more digit of d_f (spread / 10) costs about 10^%.1f× the wall time per run in this "
                         "range of N." % (1 / alpha))
        else:
            lines.append("That trend is not resolved (α is within two standard errors of 0): more seeds per N are "
                         "needed to say what a digit of d_f costs. For comparison, spread ∝ N^-1/2 with wall ∝ N "
                         "would make a digit cost 100× the wall time.")
    significant = [r["particles"] for r in rows[:-1] if r["d_f_diff_sem"] > 0
                   and r["d_f_abs_diff_from_largest"] > 2 * r["d_f_diff_sem"]]
    lines.append("The difference from the largest N exceeds two standard errors at N = %s (standard errors from "
                 "%d seeds are rough themselves: a finite-size shift shows as a trend over several N, an isolated "
                 "one is more likely noise)." % (", ".join(str(n) for n in significant), seeds) if significant else
                 "The difference from the largest N stays within two standard errors at every N: no finite-size "
                 "shift of d_f is resolved by these seeds.")
    lines.append("")
    lines.append("### Contact-time solver (bench/contact_time_accuracy, panels c and d)")
    lines.append("")
    if not have_solver:
        lines.append("Not measured: bench/contact_time_accuracy was not found next to the fractal-ed binary "
                     "(build with the benchmarks, e.g. `cmake --preset release && cmake --build --preset release`).")
        return lines
    lines.append("Pairs of unit disks at distances %s d, 1 − b from 1 (head-on) to 10^-14 (grazing), 4 per "
                 "decade, 8 orientations each (one axis-aligned, where the double inputs hold b exactly); relative "
                 "error of each double-precision formula against the same double inputs evaluated in %s. "
                 "Inputs whose rounding turns the contact into a miss are left out."
                 % (", ".join("%g" % d for d in sorted({float(s["distance"]) for s in samples})),
                    report[0].split(":", 1)[1].strip() if report else "extended precision"))
    lines.append("")
    table = _solver_table(samples)
    lines.append("| distance [d] | naive: worst / median relative error | naive: missed | stable: worst / median "
                 "| stable: missed | samples |")
    lines.append("|---|---|---|---|---|---|")
    for d in sorted({k[1] for k in table}):
        n_worst, n_median, n_missed, count = table[("naive", d)]
        s_worst, s_median, s_missed, _ = table[("stable", d)]
        lines.append("| %g | %.1e / %.1e | %d | %.1e / %.1e | %d | %d |"
                     % (d, n_worst, n_median, n_missed, s_worst, s_median, s_missed, count))
    lines.append("")
    lines.append("Cost per call (best of 25 interleaved repetitions of ≥ 10 ms over a batch of 16384 inputs, "
                 "loop included): naive %.2f ns (random inputs, about half receding) / %.2f ns (all contacting); "
                 "stable %.2f / %.2f ns."
                 % (costs.get(("naive", "random"), float("nan")), costs.get(("naive", "contacting"), float("nan")),
                    costs.get(("stable", "random"), float("nan")), costs.get(("stable", "contacting"), float("nan"))))
    lines.append("")
    lines.append("Why: the textbook discriminant b² − ac subtracts two numbers of size (|r|² − 1)|u|², so its "
                 "round-off grows with the squared distance and swamps the true value |u|²(1 − b²) at grazing "
                 "incidence; "
                 "the engine's a − (r×u)² has round-off of size |u|² (axis-aligned) to |r||u|² (any orientation, "
                 "from the cross product). Neither removes the grazing error itself: an absolute error ε|u|² in "
                 "the discriminant becomes a relative error of about ε/√(1 − b) in t, so both lose accuracy as "
                 "1 − b → 0. Near touching distance the textbook terms are themselves small (|r|² − 1 → 0).")
    worse = [d for d in sorted({k[1] for k in table}) if table[("stable", d)][0] > table[("naive", d)][0]]
    if worse:
        lines.append("At distance %s d the stable formula's worst error is larger than the naive one's: there the "
                     "cross product's round-off (ε|u|²) exceeds that of b² − ac (ε(|r|² − 1)|u|²)."
                     % ", ".join("%g" % d for d in worse))
    return lines
