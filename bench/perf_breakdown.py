#!/usr/bin/env python3
"""Where a run's time goes, by part of the engine, from a `perf record` of it.

    perf record -F 499 -o run.data build/release/fractal-ed simulate --particles 1000000 ...
    bench/perf_breakdown.py run.data

Reads `perf report --no-children --sort symbol` and sums the samples' shares by the rules
below (the first that matches a symbol wins), printing a Markdown table. The shares are of
CPU samples over all threads, not of wall time: a run on two threads whose second thread
waits shows its waits as their own rows. Inlined code counts where it was inlined (the gas's
collisions and crossings inside its event loop, a sweep's steps inside the sweep).
"""
import argparse, re, subprocess, sys

RULES = [
    ("gas: calendar (event list)", r"ParticleEventCalendar"),
    ("gas: candidates (filter, cells offered)", r"CellGasOf<\d+u>::(may_touch|offer_cells|predict_neighbourhood)"),
    # (either phase: the strips' spins and yields, and the task pool's idle workers)
    ("threads waiting (the gas's strips, the task pool)", r"sched_yield|run_strips\(\)::\{lambda|__schedule|futex"),
    ("gas: sweeps (disks listed in the cells they lie in; their steps' candidates above)", r"CellGasOf<\d+u>::sweep"),
    ("gas: event loop (collisions, crossings, rounds, undo log)", r"CellGasOf"),
    ("aggregation: event queue", r"EventQueue|vector<fractal::Event"),
    ("aggregation: broad phase (grid)", r"BroadPhase|keep_distinct|footprint_into"),
    ("aggregation: narrow phase (tree searches, near lists)",
     r"root_pairs|open_pair|\bsearch\b|first_contact|predict_pair|predict_candidates|near_use|near_list|near_pairs|"
     r"contact_time"),
    ("aggregation: merging (trees, member lists)", r"ClusterForest|Engine::merge"),
    ("aggregation: event loop, refreshes, predictions", r"Simulation::Engine"),
    ("start, observables, output files (and memory copies, sorts)", r"count_within|unwrap_cluster|analysis|to_chars|write_|ostream|spatial_order|"
     r"make_lattice|introsort|fractal_dimension|mass_radius|cluster_shapes|largest_cluster|strtod|from_chars|"
     r"memmove|memset|memcpy"),
    ("kernel (page faults, interrupts, other)", r"^\[k\]"),
]
OTHER = "other (the task pool's library, unresolved addresses, …)"


def fail(message):
    """One line on stderr and exit status 2, as fractal-ed reports bad input."""
    print("perf_breakdown.py: error: " + message, file=sys.stderr)
    sys.exit(2)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("data", help="a perf.data file of a fractal-ed run")
    p.add_argument("--symbols", action="store_true", help="also list each symbol over 0.5 %% with its category")
    a = p.parse_args()
    try:
        report = subprocess.run(["perf", "report", "-i", a.data, "--no-children", "--sort", "symbol", "--stdio"],
                                capture_output=True, text=True)
    except FileNotFoundError:
        fail("perf not found (Debian: apt-get install linux-perf)")
    if report.returncode != 0:
        said = (report.stderr.strip().splitlines() or ["no output"])[-1]
        fail(f"perf report -i {a.data} failed: {said}")
    totals, listed = {}, []
    for line in report.stdout.splitlines():
        m = re.match(r"\s+([0-9.]+)%\s+(\[.\])\s+(.*)", line)
        if not m:
            continue
        share, key = float(m.group(1)), m.group(2) + " " + m.group(3).strip()
        category = next((c for c, rule in RULES if re.search(rule, key)), OTHER)
        totals[category] = totals.get(category, 0.0) + share
        if share >= 0.5:
            listed.append((share, key, category))
    if not totals:
        fail(f"no samples with symbols in {a.data}")
    print("| part | share of CPU samples |")
    print("|---|---|")
    for category in [c for c, _ in RULES] + [OTHER]:
        if category in totals:
            print(f"| {category} | {totals[category]:.1f} % |")
    if a.symbols:
        print()
        for share, key, category in listed:
            print(f"- {share:.2f} % {key[:100]} → {category}")


if __name__ == "__main__":
    main()
