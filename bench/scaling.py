#!/usr/bin/env python3
"""Whole-run timing of `fractal-ed simulate` over N at a fixed packing fraction.

Runs each N once under /usr/bin/time -v (wall time, peak memory), reads summary.json and
prints a Markdown table with the machine, command and date, ready for bench/RESULTS.md.
Benchmarks, not tests: CI never runs this.
"""
import argparse, datetime, json, math, os, platform, subprocess, sys, tempfile, time


def machine():
    model = "unknown CPU"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def run(binary, n, nu, seed, threads, workdir):
    out = os.path.join(workdir, f"n{n}")
    cmd = [binary, "simulate", "--particles", str(n), "--packing-fraction", str(nu), "--seed", str(seed),
           "--threads", str(threads), "--quiet", "--out", out]
    timed = ["/usr/bin/time", "-v"] + cmd
    start = time.monotonic()
    proc = subprocess.run(timed, capture_output=True, text=True)
    process = time.monotonic() - start  # /usr/bin/time's own clock has 10 ms steps
    if proc.returncode != 0:
        said = [l for l in proc.stderr.splitlines() if l.startswith("fractal-ed")] or proc.stderr.splitlines()[:1]
        sys.exit(f"scaling.py: error: {' '.join(cmd)} failed (status {proc.returncode}): {said[0] if said else ''}")
    rss_kb = next(int(l.split(":")[1]) for l in proc.stderr.splitlines() if "Maximum resident" in l)
    faults = next(int(l.split(":")[1]) for l in proc.stderr.splitlines() if "Minor (reclaiming a frame)" in l)
    # `process` is the whole process (start-up, observables and output files included):
    # summary.json's total stops when the outputs start being written.
    summary = json.load(open(os.path.join(out, "summary.json")))
    return cmd, summary, rss_kb * 1024, process, faults


def main():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--binary", default=os.path.join(root, "build", "release", "fractal-ed"), help="fractal-ed to time")
    p.add_argument("--sizes", default="1000,10000,100000,1000000", help="particle counts N, comma separated")
    p.add_argument("--packing-fraction", type=float, default=0.0078, help="packing fraction of every run")
    p.add_argument("--seed", type=int, default=1, help="--seed of every run")
    p.add_argument("--threads", type=int, default=2, help="--threads of every run (issue 3's table: 2)")
    a = p.parse_args()
    try:
        sizes = [int(s) for s in a.sizes.split(",")]
    except ValueError:
        p.error(f"--sizes: expected whole numbers separated by commas, not '{a.sizes}'")
    if not sizes or min(sizes) < 1 or a.threads < 1 or not 0 < a.packing_fraction < 0.907:
        p.error("need sizes >= 1, --threads >= 1 and a packing fraction between 0 and 0.907")
    if not os.access(a.binary, os.X_OK):
        p.error(f"--binary {a.binary}: not an executable (build with cmake --preset release && cmake --build --preset release)")
    rows = []
    with tempfile.TemporaryDirectory() as work:
        try:
            for n in sizes:
                cmd, s, rss, process, faults = run(a.binary, n, a.packing_fraction, a.seed, a.threads, work)
                w = s["wall_seconds"]
                rows.append((n, w["thermalize"], w["aggregate"], w["total"], process, rss, s["elastic_collisions"],
                             s["merges"], s["events"], s["clusters"], faults, s.get("huge_pages")))
                print(f"N={n}: {process:.2f} s", file=sys.stderr)
        except KeyboardInterrupt:  # the table of the sizes finished so far
            print(f"interrupted: the table holds the {len(rows)} size(s) finished", file=sys.stderr)
    if not rows:
        sys.exit(130)
    print(f"Machine: {machine()}  ")
    print(f"Date: {datetime.date.today().isoformat()}  ")
    print(f"Command: `bench/scaling.py --sizes {a.sizes} --packing-fraction {a.packing_fraction} "
          f"--seed {a.seed} --threads {a.threads}` (each row: `fractal-ed simulate --particles N "
          f"--packing-fraction {a.packing_fraction} --seed {a.seed} --threads {a.threads} --quiet`)\n")
    print("(total: summary.json's, to the end of the run; process: the whole process, observables and output "
          "files included, from /usr/bin/time)\n")
    print("| N | thermalize s | aggregate s | total s | process s | peak RSS MB | bytes/particle | elastic collisions | elastic collisions/s | merges | events | clusters left | page faults | huge pages |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n, th, ag, tot, proc, rss, ec, m, ev, cl, faults, huge in rows:
        rate = ec / th if th > 0 else float("nan")
        print(f"| {n} | {th:.3f} | {ag:.3f} | {tot:.3f} | {proc:.2f} | {rss/1e6:.1f} | {rss/n:.0f} | {ec} | {rate:.3g} | {m} | {ev} | {cl} | {faults} | {'yes' if huge else 'no'} |")
    if len(rows) >= 2:
        print()
        for (n0, *_r0), (n1, *_r1) in zip(rows, rows[1:]):
            t0 = next(r[4] for r in rows if r[0] == n0)
            t1 = next(r[4] for r in rows if r[0] == n1)
            if t0 > 0 and t1 > 0:
                print(f"- whole-process exponent N={n0}→{n1}: {math.log(t1 / t0) / math.log(n1 / n0):.2f}")
        (first, last) = (rows[0], rows[-1])
        if len(rows) > 2 and first[4] > 0 and last[4] > 0:
            print(f"- whole-process exponent N={first[0]}→{last[0]}: "
                  f"{math.log(last[4] / first[4]) / math.log(last[0] / first[0]):.2f}")


if __name__ == "__main__":
    main()
