#!/usr/bin/env python3
"""Whole-run timing of `fractal-ed simulate` over N, at one or more packing fractions.

Runs each N once per packing fraction under /usr/bin/time -v (wall time, peak memory), reads
summary.json and prints one Markdown table per packing fraction, with the machine, the date
and time, the fractal-ed that ran (version and SHA-256) and the command, ready for
bench/RESULTS.md; --results bench/RESULTS.md also puts it there, as the newest section. Rows
that are rows of issue 3's table (N = 10^6 at 0.0078, 0.078 and 0.78, N = 10^7 at 0.0078) are
checked against its targets. Benchmarks, not tests: CI runs this only at N = 200.

Issue 3's table: --sizes 1000000 --packing-fraction 0.0078,0.078,0.78, then --sizes 10000000
--packing-fraction 0.0078; its N-scaling series: --sizes 10000,31623,100000,316228,1000000
--packing-fraction 0.0078,0.078,0.78 (bench/plot_scaling.py draws them).
"""
import argparse, datetime, hashlib, json, math, os, platform, shlex, subprocess, sys, tempfile, time

# Issue 3's table: (N, packing fraction) -> (wall seconds, peak bytes).
TARGETS = {(1000000, 0.0078): (60.0, 300e6), (1000000, 0.078): (60.0, 300e6), (1000000, 0.78): (60.0, 300e6),
           (10000000, 0.0078): (900.0, 3e9)}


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


def identify(binary):
    """fractal-ed's version and the SHA-256 of its binary (the version does not change with the engine)."""
    version = subprocess.run([binary, "--version"], capture_output=True, text=True).stdout.strip()
    digest = hashlib.sha256()
    with open(binary, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return version or "unknown version", digest.hexdigest()


def lattice_for(n, nu, lattice):
    """The square lattice where it holds N at nu (the paper's start), else hexagonal; or as asked."""
    if lattice != "auto":
        return lattice
    return "square" if math.sqrt(n * math.pi / (4.0 * nu)) / math.ceil(math.sqrt(n)) >= 1.0 else "hexagonal"


def simulate_command(binary, n, nu, seed, threads, lattice, out):
    return [binary, "simulate", "--particles", str(n), "--packing-fraction", str(nu), "--seed", str(seed),
            "--threads", str(threads), "--lattice", lattice, "--quiet", "--out", out]


class RunFailed(Exception):
    pass


def run(cmd, out):
    timed = ["/usr/bin/time", "-v"] + cmd
    start = time.monotonic()
    try:
        proc = subprocess.run(timed, capture_output=True, text=True)
    except FileNotFoundError:
        raise RunFailed("/usr/bin/time not found (Debian: apt-get install time)")
    process = time.monotonic() - start  # /usr/bin/time's own clock has 10 ms steps
    if proc.returncode != 0:
        lines = proc.stderr.splitlines()
        said = ([l for l in lines if l.startswith("fractal-ed: error")] or [l for l in lines if l.startswith("fractal-ed")]
                or lines[:1])
        raise RunFailed(f"{shlex.join(cmd)} failed (status {proc.returncode}): {said[0] if said else ''}")
    try:
        rss_kb = next(int(l.split(":")[1]) for l in proc.stderr.splitlines() if "Maximum resident" in l)
        faults = next(int(l.split(":")[1]) for l in proc.stderr.splitlines() if "Minor (reclaiming a frame)" in l)
    except StopIteration:
        raise RunFailed("/usr/bin/time -v printed no peak memory or page faults (GNU time needed)")
    # `process` is the whole process (start-up, observables and output files included):
    # summary.json's total stops when the outputs start being written.
    try:
        summary = json.load(open(os.path.join(out, "summary.json")))
        summary["wall_seconds"]["total"]
    except (OSError, ValueError, KeyError) as e:
        raise RunFailed(f"{shlex.join(cmd)}: its summary.json cannot be read ({e})")
    return summary, rss_kb * 1024, process, faults


def table(nu, seed, threads, rows):
    """One series' Markdown: its command line, the table, the growth exponents and the targets it meets."""
    lattices = sorted({r[-1] for r in rows})
    lattice = lattices[0] if len(lattices) == 1 else "L (the lattice column)"
    lines = [f"Series ν = {nu}: each row `fractal-ed simulate --particles N --packing-fraction {nu} --seed {seed} "
             f"--threads {threads} --lattice {lattice} --quiet`\n",
             "| N | thermalize s | aggregate s | total s | process s | peak RSS MB | bytes/particle | elastic collisions "
             "| elastic collisions/s | merges | events | clusters left | page faults | huge pages | lattice |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for n, th, ag, tot, proc, rss, ec, m, ev, cl, faults, huge, lat in rows:
        rate = ec / th if th > 0 else float("nan")
        lines.append(f"| {n} | {th:.3f} | {ag:.3f} | {tot:.3f} | {proc:.2f} | {rss/1e6:.1f} | {rss/n:.0f} | {ec} | "
                     f"{rate:.3g} | {m} | {ev} | {cl} | {faults} | {'yes' if huge else 'no'} | {lat} |")
    notes = []
    for (n0, *_), (n1, *_) in zip(rows, rows[1:]):
        t0 = next(r[4] for r in rows if r[0] == n0)
        t1 = next(r[4] for r in rows if r[0] == n1)
        if t0 > 0 and t1 > 0 and n1 != n0:
            notes.append(f"- whole-process exponent N={n0}→{n1}: {math.log(t1 / t0) / math.log(n1 / n0):.2f}")
    first, last = rows[0], rows[-1]
    if len(rows) > 2 and first[4] > 0 and last[4] > 0 and last[0] != first[0]:
        notes.append(f"- whole-process exponent N={first[0]}→{last[0]}: "
                     f"{math.log(last[4] / first[4]) / math.log(last[0] / first[0]):.2f} (issue 3: about 1.15 at most)")
    for n, th, ag, tot, proc, rss, *_ in rows:
        target = TARGETS.get((n, nu))
        if target:
            holds = proc <= target[0] and rss <= target[1]
            notes.append(f"- issue 3's row N = {n}, ν = {nu}: {proc:.2f} s (target ≤ {target[0]:.0f} s), "
                         f"{rss/1e6:.1f} MB (target ≤ {target[1]/1e6:.0f} MB): {'holds' if holds else 'does not hold'}")
    if notes:
        lines.append("")
        lines.extend(notes)
    return "\n".join(lines) + "\n"


def put_into(path, section):
    """Puts `section` into a RESULTS.md-style file as its newest section (before its first '## '
    heading, or at its end), written beside it and renamed over it (over the file a link
    names, keeping its mode)."""
    path = os.path.realpath(path)
    text = open(path, encoding="utf-8").read()
    if text.startswith("## "):
        at = 0
    elif "\n## " in text:
        at = text.index("\n## ") + 1
    else:
        text = text.rstrip("\n") + "\n\n"
        at = len(text)
    temporary = f"{path}.tmp.{os.getpid()}"
    try:
        with open(temporary, "w", encoding="utf-8") as f:
            f.write(text[:at] + section + "\n" + text[at:])
        os.chmod(temporary, os.stat(path).st_mode & 0o7777)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)


def main():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--binary", default=os.path.join(root, "build", "release", "fractal-ed"),
                   help="fractal-ed to time (default: build/release/fractal-ed of this tree)")
    p.add_argument("--sizes", default="1000,10000,100000,1000000", help="particle counts N, comma separated "
                   "(default 1000,10000,100000,1000000)")
    p.add_argument("--packing-fraction", default="0.0078", help="packing fractions, comma separated: one series "
                   "each (default 0.0078)")
    p.add_argument("--lattice", choices=("auto", "square", "hexagonal"), default="auto",
                   help="initial lattice of every run (default auto: square where it holds N, as the paper starts, "
                        "else hexagonal)")
    p.add_argument("--seed", type=int, default=1, help="--seed of every run (default 1)")
    p.add_argument("--threads", type=int, default=2, help="--threads of every run (default 2, issue 3's table)")
    p.add_argument("--results", metavar="FILE", help="also put the tables into FILE (e.g. bench/RESULTS.md) as its "
                   "newest section, under a heading of --title")
    p.add_argument("--title", default="Whole runs", help="the heading of that section (default 'Whole runs'; the "
                   "date is added)")
    a = p.parse_args()
    try:
        sizes = [int(s) for s in a.sizes.split(",")]
    except ValueError:
        p.error(f"--sizes: expected whole numbers separated by commas, not '{a.sizes}'")
    try:
        fractions = [float(s) for s in a.packing_fraction.split(",")]
    except ValueError:
        p.error(f"--packing-fraction: expected numbers separated by commas, not '{a.packing_fraction}'")
    if not sizes or min(sizes) < 1 or a.threads < 1 or not all(0 < nu < 0.907 for nu in fractions):
        p.error("need sizes >= 1, --threads >= 1 and packing fractions between 0 and 0.907")
    if not os.access(a.binary, os.X_OK):
        p.error(f"--binary {a.binary}: not an executable (build with cmake --preset release && cmake --build --preset release)")
    if a.results and not (os.path.isfile(a.results) and os.access(a.results, os.W_OK) and
                          os.access(os.path.dirname(os.path.realpath(a.results)), os.W_OK)):
        p.error(f"--results {a.results}: not a file that can be written (in a folder that can be written)")
    version, digest = identify(a.binary)
    started = datetime.datetime.now().astimezone()
    series = []  # (nu, rows)
    failure = None
    # (ignore_cleanup_errors: after a Ctrl-C the interrupted fractal-ed may still be writing)
    with tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as work:
        try:
            for nu in fractions:
                rows = []
                series.append((nu, rows))
                for n in sizes:
                    lattice = lattice_for(n, nu, a.lattice)
                    out = os.path.join(work, f"n{n}_nu{nu}")
                    s, rss, process, faults = run(simulate_command(a.binary, n, nu, a.seed, a.threads, lattice, out),
                                                  out)
                    w = s["wall_seconds"]
                    rows.append((n, w["thermalize"], w["aggregate"], w["total"], process, rss, s["elastic_collisions"],
                                 s["merges"], s["events"], s["clusters"], faults, s.get("huge_pages"), lattice))
                    print(f"N={n}, ν={nu}: {process:.2f} s", file=sys.stderr)
        except KeyboardInterrupt:  # the tables of the runs finished so far
            failure = ("interrupted", 130)
        except RunFailed as e:
            failure = (str(e), 1)
    series = [(nu, rows) for nu, rows in series if rows]
    if series:
        header = [f"Machine: {machine()}  ",
                  f"Date: {started.isoformat(timespec='seconds')}  ",
                  f"Binary: {a.binary} ({version}, SHA-256 {digest[:16]}…)  ",
                  f"Command: `bench/scaling.py {shlex.join(sys.argv[1:])}`\n",
                  "(total: summary.json's, to the end of the run; process: the whole process, observables and output "
                  "files included, from /usr/bin/time)\n"]
        section = "\n".join(header) + "\n" + "\n".join(
            table(nu, a.seed, a.threads, rows) for nu, rows in series)
        print(section, end="")
        if a.results:
            put_into(a.results, f"## {a.title} (bench/scaling.py, {started.date().isoformat()})\n\n" + section)
            print(f"scaling.py: the tables are in {a.results}", file=sys.stderr)
    if failure:
        kept = sum(len(rows) for _, rows in series)
        print(f"scaling.py: {'error: ' if failure[1] == 1 else ''}{failure[0]}; the tables hold the {kept} run(s) "
              "finished", file=sys.stderr)
        sys.exit(failure[1])


if __name__ == "__main__":
    main()
