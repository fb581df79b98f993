#!/usr/bin/env bash
# The command line as a user meets it: a small run writes every documented file; each bad
# input gives exit status 2 and exactly one line on stderr; --initial reproduces a run.
set -u
bin=$(realpath "$1")  # absolute: some checks run from other folders
source "$(dirname "$0")/cli_helpers.sh"

# A small complete run.
if "$bin" simulate --particles 400 --packing-fraction 0.05 --quiet --log-merges --out "$work/run" > "$work/stdout"; then
  pass "small run exits 0"
else
  fail "small run exited $?"
fi
for f in summary.json initial.csv final.csv timeseries.csv merges.csv; do
  [ -s "$work/run/$f" ] && pass "$f written" || fail "$f missing"
done
head -1 "$work/run/initial.csv" | grep -qx "id,x,y,vx,vy" && pass "initial.csv header" || fail "initial.csv header"
head -1 "$work/run/final.csv" | grep -qx "id,x,y,cluster" && pass "final.csv header" || fail "final.csv header"
head -1 "$work/run/timeseries.csv" |
  grep -qx "time,clusters,mean_cluster_size,weight_average_cluster_size,kinetic_energy_per_particle" &&
  pass "timeseries.csv header" || fail "timeseries.csv header"
head -1 "$work/run/merges.csv" | grep -qx "time,particle_i,particle_j,cluster_size" && pass "merges.csv header" || fail "merges.csv header"
[ "$(($(wc -l < "$work/run/merges.csv") - 1))" -eq 399 ] && pass "399 merges logged" || fail "merge count"
python3 - "$work/run/summary.json" <<'PY' && pass "summary.json fields" || fail "summary.json fields"
import json, sys
s = json.load(open(sys.argv[1]))
need = ["particles", "box_size", "packing_fraction", "seed", "threads", "lattice", "final_time", "clusters", "merges",
        "elastic_collisions", "events", "wall_seconds", "peak_rss_bytes", "state_hash", "version"]
missing = [k for k in need if k not in s]
assert not missing, missing
assert all(k in s["wall_seconds"] for k in ("thermalize", "aggregate", "total"))
assert s["particles"] == 400 and s["clusters"] == 1 and s["merges"] == 399
assert s["snapshots"] == []
PY
python3 - "$work/run/summary.json" "$work/run/timeseries.csv" <<'PY' && pass "observables, weight average" || fail "observables"
import csv, json, math, sys
s = json.load(open(sys.argv[1]))
o = s["observables"]
fd = o["fractal_dimension"]
assert fd["cluster_size"] == 400 and fd["centres"] == 10 and fd["seed"] == 1, fd
assert 1.2 < fd["d_f"] < 2.1 and fd["error"] > 0 and len(fd["fit_range"]) == 2, fd
for part in ("inner_third", "outer_third"):
    assert math.isfinite(fd[part]["d_f"]) and math.isfinite(fd[part]["error"]), part
assert fd["periodic"]["distances"] == "periodic"
for key, name in (("mean_cluster_size", "z"), ("kinetic_energy", "delta")):
    fit = o[key]
    assert math.isfinite(fit[name]) and fit["error"] > 0 and fit["fit"]["points"] >= 3, (key, fit)
    assert fit["fit_range"][0] < fit["fit_range"][1], fit
assert o["cluster_mass_radius"]["d_f"] is None and "reason" in o["cluster_mass_radius"]
assert "scaling_range_rule" in o and "analyze" in o["computed_by"] and o["snapshots"] == []
# The time series: weight average >= number average, both N at the end.
rows = list(csv.DictReader(open(sys.argv[2])))
for r in rows:
    assert float(r["weight_average_cluster_size"]) >= float(r["mean_cluster_size"]), r
assert float(rows[-1]["weight_average_cluster_size"]) == 400.0 and float(rows[0]["weight_average_cluster_size"]) == 1.0
PY
grep -q "state hash" "$work/stdout" && pass "summary paragraph on stdout" || fail "summary paragraph"
ls "$work/run" | grep -q tmp && fail "temporary file left" || pass "no temporary files"

# --initial from the written initial state reproduces the aggregation bit for bit.
box=$(python3 -c "import json;print(repr(json.load(open('$work/run/summary.json'))['box_size']))")
"$bin" simulate --initial "$work/run/initial.csv" --box-size "$box" --quiet --log-merges --out "$work/again" > /dev/null
cmp -s "$work/run/merges.csv" "$work/again/merges.csv" && pass "--initial reproduces the merges" || fail "--initial differs"
h1=$(python3 -c "import json;print(json.load(open('$work/run/summary.json'))['state_hash'])")
h2=$(python3 -c "import json;print(json.load(open('$work/again/summary.json'))['state_hash'])")
[ "$h1" = "$h2" ] && pass "--initial reproduces the hash" || fail "hash differs"
# No elastic phase ran there (nor with --thermalize-collisions 0): thermalize_stop says so.
"$bin" simulate --particles 50 --thermalize-collisions 0 --quiet --out "$work/k0" > /dev/null
[ "$(python3 -c "import json;print(json.load(open('$work/again/summary.json'))['thermalize_stop'])")" = skipped ] &&
  [ "$(python3 -c "import json;print(json.load(open('$work/k0/summary.json'))['thermalize_stop'])")" = skipped ] &&
  [ "$(python3 -c "import json;print(json.load(open('$work/run/summary.json'))['thermalize_stop'])")" = done ] &&
  pass "thermalize_stop is skipped where no elastic phase ran" || fail "thermalize_stop without an elastic phase"
# Its id column places the rows: the same file with its rows reversed is the same run.
{ head -1 "$work/run/initial.csv"; tail -n +2 "$work/run/initial.csv" | tac; } > "$work/reversed.csv"
"$bin" simulate --initial "$work/reversed.csv" --box-size "$box" --quiet --out "$work/reversed" > /dev/null
h3=$(python3 -c "import json;print(json.load(open('$work/reversed/summary.json'))['state_hash'])")
[ "$h1" = "$h3" ] && pass "--initial places rows by their ids" || fail "reversed rows: hash $h3, not $h1"
# Ids that are not 0 ... N-1 (here 1-based) are ignored, with a warning: the file's row order.
python3 -c "
import csv,sys
rows=list(csv.reader(open('$work/run/initial.csv')))
w=csv.writer(open('$work/onebased.csv','w'),lineterminator='\\n'); w.writerow(rows[0])
for r in rows[1:]: w.writerow([str(int(r[0])+1)]+r[1:])"
"$bin" simulate --initial "$work/onebased.csv" --box-size "$box" --out "$work/onebased" > /dev/null 2> "$work/onebased.err"
h4=$(python3 -c "import json;print(json.load(open('$work/onebased/summary.json'))['state_hash'])")
[ "$h1" = "$h4" ] && grep -q "warning: .*id column does not list 0 ... N - 1" "$work/onebased.err" &&
  pass "1-based ids: row order, with a warning" || fail "1-based ids: hash $h4, $(cat "$work/onebased.err")"

# Huge pages: on by default (summary.json says so), off with FRACTAL_HUGE_PAGES=0 or when the
# caller's GLIBC_TUNABLES sets glibc.malloc.hugetlb itself; the same outputs either way.
"$bin" simulate --particles 3000 --quiet --log-merges --out "$work/pages_on" > /dev/null
FRACTAL_HUGE_PAGES=0 "$bin" simulate --particles 3000 --quiet --log-merges --out "$work/pages_off" > /dev/null
GLIBC_TUNABLES=glibc.malloc.hugetlb=0 "$bin" simulate --particles 3000 --quiet --log-merges --out "$work/pages_own" > /dev/null
pages() { python3 -c "import json;print(json.load(open('$work/$1/summary.json'))['huge_pages'])"; }
[ "$(pages pages_on)" = True ] && [ "$(pages pages_off)" = False ] && [ "$(pages pages_own)" = False ] &&
  pass "huge pages by default, off with FRACTAL_HUGE_PAGES=0 or the caller's GLIBC_TUNABLES" ||
  fail "huge pages: default $(pages pages_on), FRACTAL_HUGE_PAGES=0 $(pages pages_off), own tunable $(pages pages_own)"
cmp -s "$work/pages_on/merges.csv" "$work/pages_off/merges.csv" && cmp -s "$work/pages_on/final.csv" "$work/pages_off/final.csv" &&
  pass "huge pages change no output" || fail "huge pages change the outputs"
FRACTAL_HUGE_PAGES=yes expect_error "bad FRACTAL_HUGE_PAGES" simulate --particles 100 --out "$work/e"

# The elastic gas's filter width: 8, 4 or 2 lanes (by the CPU; 4 at most in a crowded gas), in a
# dilute gas and in a crowded one.
lanes() { python3 -c "import json;print(json.load(open('$work/$1/summary.json'))['gas_filter_lanes'])"; }
"$bin" simulate --particles 3000 --packing-fraction 0.7 --quiet --out "$work/crowded" > /dev/null
case "$(lanes pages_on)/$(lanes crowded)" in
  8/4 | 4/4 | 2/2) pass "summary.json names the gas filter's lanes" ;;
  *) fail "gas_filter_lanes: dilute $(lanes pages_on), crowded $(lanes crowded)" ;;
esac
"$bin" simulate --particles 3000 --gas-filter-lanes 2 --quiet --log-merges --out "$work/two_lanes" > /dev/null
[ "$(lanes two_lanes)" = 2 ] && cmp -s "$work/pages_on/merges.csv" "$work/two_lanes/merges.csv" &&
  cmp -s "$work/pages_on/final.csv" "$work/two_lanes/final.csv" && pass "--gas-filter-lanes 2 changes no output" ||
  fail "--gas-filter-lanes 2: lanes $(lanes two_lanes) or different outputs"
"$bin" simulate --particles 3000 --gas-filter-lanes 4 --quiet --log-merges --out "$work/four_lanes" > /dev/null
case "$(lanes four_lanes)" in 4 | 2) true ;; *) false ;; esac && cmp -s "$work/pages_on/merges.csv" "$work/four_lanes/merges.csv" &&
  cmp -s "$work/pages_on/final.csv" "$work/four_lanes/final.csv" && pass "--gas-filter-lanes 4 changes no output" ||
  fail "--gas-filter-lanes 4: lanes $(lanes four_lanes) or different outputs"
expect_error "bad --gas-filter-lanes" simulate --particles 100 --gas-filter-lanes 3 --out "$work/e"

# Bad input: status 2 and one line on stderr.
printf 'x,y,vx,vy\n1,1,0,0\n1,nan,0,0\n' > "$work/nan.csv"
printf 'x,y,vx\n1,1,0\n' > "$work/nocol.csv"
touch "$work/a_file"
expect_error "zero particles" simulate --particles 0 --out "$work/e"
expect_error "negative particles" simulate --particles -5 --out "$work/e"
expect_error "non-numeric particles" simulate --particles lots --out "$work/e"
expect_error "packing fraction above the square limit" simulate --particles 100 --packing-fraction 0.8 --out "$work/e"
expect_error "non-positive packing fraction" simulate --packing-fraction 0 --out "$work/e"
expect_error "both nu and L" simulate --packing-fraction 0.1 --box-size 100 --out "$work/e"
expect_error "unknown flag" simulate --frobnicate --out "$work/e"
expect_error "unknown lattice" simulate --lattice triangular --out "$work/e"
expect_error "zero threads" simulate --threads 0 --out "$work/e"
expect_error "out is a file" simulate --particles 10 --out "$work/a_file"
expect_error "missing initial file" simulate --initial "$work/none.csv" --box-size 10 --out "$work/e"
expect_error "initial without box" simulate --initial "$work/nan.csv" --out "$work/e"
expect_error "NaN in initial" simulate --initial "$work/nan.csv" --box-size 10 --out "$work/e"
expect_error "missing column" simulate --initial "$work/nocol.csv" --box-size 10 --out "$work/e"
expect_error "more particles than memory holds" simulate --particles 4000000000 --out "$work/e"
expect_error "negative thermalization count" simulate --thermalize-collisions -1 --out "$work/e"
expect_error "zero box size" simulate --box-size 0 --out "$work/e"
expect_error "no subcommand"
"$bin" simulat --particles 10 2>&1 | grep -q "unknown command 'simulat'" && pass "a mistyped command is named" ||
  fail "a mistyped command: $("$bin" simulat --particles 10 2>&1)"
expect_error "empty --out" simulate --particles 10 --out ""
expect_error "empty --checkpoint" simulate --particles 10 --checkpoint "" --out "$work/e"
expect_error "hexadecimal packing fraction" simulate --particles 10 --packing-fraction 0x0.1p0 --out "$work/e"
expect_error "hexadecimal snapshot time" simulate --particles 10 --snapshots-at-times 0x10 --out "$work/e"
expect_error "a newline in a path is one line" simulate --particles 10 --out "$work/a_file/a
b"
expect_error "negative seed" simulate --particles 10 --seed -1 --out "$work/e"
expect_error "seed beyond 64 bits" simulate --particles 10 --seed 18446744073709551616 --out "$work/e"
# A leading zero is not octal: --seed 010 is seed 10.
"$bin" simulate --particles 50 --seed 010 --quiet --out "$work/s010" > /dev/null
"$bin" simulate --particles 50 --seed 10 --quiet --out "$work/s10" > /dev/null
cmp -s "$work/s010/final.csv" "$work/s10/final.csv" && grep -q '"seed": 10,' "$work/s010/summary.json" &&
  pass "--seed 010 is seed 10" || fail "--seed 010 is not seed 10"
expect_error "negative analyze seed" analyze "$work/e" --seed -3
expect_error "seed with --initial" simulate --initial "$work/run/initial.csv" --box-size "$box" --seed 3 --out "$work/e"
expect_error "empty thread count" speedup --particles 10 --threads-list 1,,2 --out "$work/e"
expect_error "zero thread count" speedup --particles 10 --threads-list 0,2 --out "$work/e"
expect_error "thread count listed twice" speedup --particles 10 --threads-list 1,2,02 --out "$work/e"
grep -q "^fractal-ed: error: --threads-list 1,2,02: 2 is listed twice$" "$work/err" &&
  pass "a twice-listed thread count is named" || fail "a twice-listed thread count: $(cat "$work/err")"
mkdir -p "$work/spdir/speedup.csv"
expect_error "speedup.csv is a folder" speedup --particles 10 --threads-list 1,2 --out "$work/spdir"
# A path the run cannot write is found before it starts, and an earlier run's outputs in the
# same folder stay as they were (not a new initial.csv beside the old final.csv).
"$bin" simulate --particles 300 --log-merges --quiet --out "$work/keep" > /dev/null
cp -r "$work/keep" "$work/keep.before"
expect_error "checkpoint in a missing folder" simulate --particles 300 --seed 7 --max-time 5 \
  --checkpoint "$work/none/x.ckpt" --out "$work/keep"
expect_error "checkpoint is a folder" simulate --particles 300 --seed 7 --max-time 5 --checkpoint "$work" --out "$work/keep"
diff -r "$work/keep" "$work/keep.before" > /dev/null && pass "outputs untouched by a run refused for its checkpoint" ||
  fail "a refused run changed the outputs in its folder"
expect_error "checkpoint in a missing folder, new --out" simulate --particles 300 --snapshots-at-clusters 10 \
  --checkpoint "$work/none/x.ckpt" --out "$work/fresh"
[ ! -e "$work/fresh" ] && pass "a refused run creates no folder" || fail "a refused run created --out"
mkdir -p "$work/dirs/summary.json"
expect_error "summary.json is a folder" simulate --particles 300 --out "$work/dirs"
[ ! -e "$work/dirs/initial.csv" ] && pass "nothing written before the refusal" || fail "initial.csv written before the refusal"
mkdir -p "$work/snapfile" && touch "$work/snapfile/snapshots"
expect_error "snapshots is a file" simulate --particles 300 --snapshots-at-clusters 10 --out "$work/snapfile"
"$bin" simulate --initial "$work/nan.csv" --box-size 10 --out "$work/e" 2>&1 | grep -q "nan.csv:3:" &&
  pass "NaN error names the line" || fail "NaN error names no line"
# A snapshot's own file name taken by a folder is found before the run starts too (once N is
# known), and the earlier run in the folder stays whole.
"$bin" simulate --particles 300 --snapshots-at-clusters 5000,10 --quiet --out "$work/snapkeep" > /dev/null
rm "$work/snapkeep/snapshots/clusters_000010.csv" && mkdir "$work/snapkeep/snapshots/clusters_000010.csv"
cp -r "$work/snapkeep" "$work/snapkeep.before"
expect_error "a snapshot's file is a folder" simulate --particles 300 --seed 7 --snapshots-at-clusters 5000,10 \
  --out "$work/snapkeep"
rm -rf "$work/snapkeep/snapshots/clusters_000300.xyz" && mkdir "$work/snapkeep/snapshots/clusters_000300.xyz"
expect_error "the start's snapshot (a value >= N) is a folder" simulate --particles 300 --seed 7 \
  --snapshots-at-clusters 5000 --out "$work/snapkeep"
rmdir "$work/snapkeep/snapshots/clusters_000300.xyz" && cp "$work/snapkeep.before/snapshots/clusters_000300.xyz" \
  "$work/snapkeep/snapshots/"
diff -r "$work/snapkeep" "$work/snapkeep.before" > /dev/null && pass "outputs untouched by a run refused for a snapshot" ||
  fail "a run refused for a snapshot changed the folder"
# The checkpoint may be none of the run's files, nor its --initial.
cp "$work/run/initial.csv" "$work/mine.csv"
expect_error "checkpoint is the --initial file" simulate --initial "$work/mine.csv" --box-size "$box" --max-events 100 \
  --checkpoint "$work/mine.csv" --out "$work/cki"
cmp -s "$work/mine.csv" "$work/run/initial.csv" && pass "the --initial file is kept" || fail "the --initial file was overwritten"
mkdir -p "$work/ckf" "$work/cks/snapshots"
expect_error "checkpoint is final.csv" simulate --particles 300 --max-events 100 --checkpoint "$work/ckf/final.csv" \
  --out "$work/ckf"
expect_error "checkpoint is a snapshot" simulate --particles 300 --max-events 100 --snapshots-at-clusters 10 \
  --checkpoint "$work/cks/./snapshots/clusters_000010.xyz" --out "$work/cks"
"$bin" simulate --particles 300 --max-time 5 --checkpoint "$work/newout/run.ckpt" --quiet --out "$work/newout" > /dev/null &&
  [ -s "$work/newout/run.ckpt" ] && [ -s "$work/newout/summary.json" ] && pass "a checkpoint inside a new --out" ||
  fail "a checkpoint inside a new --out"
mkdir -p "$work/cks2"
expect_error "checkpoint is the snapshots folder" simulate --particles 300 --snapshots-at-clusters 5000 \
  --checkpoint "$work/cks2/snapshots" --out "$work/cks2"
expect_error "checkpoint is --out itself" simulate --particles 300 --checkpoint "$work/ckself" --out "$work/ckself"
[ ! -e "$work/ckself" ] && pass "no folder left by a checkpoint named as --out" || fail "a folder left by --checkpoint = --out"
expect_error "checkpoint is final.csv, nested new --out" simulate --particles 300 --max-events 100 \
  --checkpoint "$work/nest/q/r/final.csv" --out "$work/nest/q/r"
[ ! -e "$work/nest" ] && pass "a refused run removes every folder it made" || fail "a refused run left $(find "$work/nest")"
# A run that fails after staging files (here a file size limit, as a full disk) leaves no file
# and no folder of its own; one that cannot write its checkpoint as it stops still writes its
# outputs, then says so in one line.
(trap '' XFSZ; ulimit -f 180; "$bin" simulate --particles 2000 --seed 5 --snapshots-at-clusters 100 --quiet \
  --out "$work/full" > /dev/null 2> "$work/full.err")
status=$?
[ "$status" -eq 2 ] && [ "$(wc -l < "$work/full.err")" -eq 1 ] && [ ! -e "$work/full" ] &&
  pass "a run failing late leaves nothing: $(cat "$work/full.err")" ||
  fail "a run failing late: status $status, $(cat "$work/full.err"), left $(find "$work/full" 2>/dev/null | tr '\n' ' ')"
mkdir -p "$work/ckfull"
(trap '' XFSZ; ulimit -f 200; "$bin" simulate --particles 2000 --seed 5 --max-events 5000 --checkpoint "$work/ckfull/run.ckpt" \
  --quiet --out "$work/ckfull" > /dev/null 2> "$work/ckfull.err")
status=$?
[ "$status" -eq 2 ] && grep -q "error: .*run.ckpt: .*(the outputs are written)" "$work/ckfull.err" &&
  [ "$(grep -c error "$work/ckfull.err")" -eq 1 ] && [ -s "$work/ckfull/summary.json" ] && [ -s "$work/ckfull/final.csv" ] &&
  pass "a checkpoint that cannot be written costs no output" || fail "checkpoint failure at the stop: $(cat "$work/ckfull.err")"
# The square lattice at nu = pi/4 exactly touches everywhere: its thermalization stalls (it
# collided at t = 0 forever) with a warning, and the aggregation follows.
timeout 120 "$bin" simulate --particles 400 --packing-fraction 0.7853981633974483 --quiet --out "$work/pi4" \
  > /dev/null 2> "$work/pi4.err"
status=$?
[ "$status" -eq 0 ] && grep -q "warning: thermalization ended early (stalled)" "$work/pi4.err" &&
  grep -q '"clusters": 1,' "$work/pi4/summary.json" && pass "a lattice in contact stalls, then aggregates" ||
  fail "lattice in contact: status $status, $(cat "$work/pi4.err")"

# Whether a run into folder $1 has begun its aggregation: its initial.csv is being written
# (staged beside its name until the run ends) or in place.
aggregating() { compgen -G "$1/initial.csv.tmp.*" > /dev/null || [ -s "$1/initial.csv" ]; }

# The same for a run stopped by SIGINT (its checkpoint's folder removed while it runs): the
# one line says it was interrupted.
mkdir -p "$work/ckgone"
"$bin" simulate --particles 400000 --thermalize-collisions 0 --quiet --checkpoint "$work/ckgone/run.ckpt" \
  --out "$work/ckint" > /dev/null 2> "$work/ckint.err" &
pid=$!
for _ in $(seq 1 100); do aggregating "$work/ckint" && break; sleep 0.1; done
rm -rf "$work/ckgone"
sleep 0.5
kill -INT "$pid"
wait "$pid"
status=$?
[ "$status" -eq 2 ] && [ "$(wc -l < "$work/ckint.err")" -eq 1 ] &&
  grep -q "error: .*run.ckpt.* (the run was interrupted; its outputs are written)" "$work/ckint.err" &&
  grep -q '"stop": "interrupted"' "$work/ckint/summary.json" &&
  pass "an interrupted run whose checkpoint fails says both: $(cat "$work/ckint.err")" ||
  fail "interrupt with a failing checkpoint: status $status, $(cat "$work/ckint.err")"
# A periodic checkpoint that cannot be written is a warning, and the run goes on to the same
# files as a run without checkpoints (not a folder half of this run, half of the one before).
A=(--particles 1000 --log-merges --snapshots-at-clusters 500,10 --thermalize-collisions 0 --quiet)
"$bin" simulate "${A[@]}" --seed 7 --out "$work/pfull" > /dev/null
"$bin" simulate "${A[@]}" --out "$work/pclean" > /dev/null
(trap '' XFSZ; ulimit -f 150; "$bin" simulate "${A[@]}" --validate 1 --checkpoint "$work/pfull.ckpt" --checkpoint-every 0.05 \
  --out "$work/pfull" > /dev/null 2> "$work/pfull.err")
status=$?
same=1
for f in initial.csv final.csv merges.csv timeseries.csv snapshots/clusters_000500.xyz snapshots/clusters_000010.csv; do
  cmp -s "$work/pfull/$f" "$work/pclean/$f" || same=0
done
[ "$status" -eq 0 ] && [ "$same" -eq 1 ] && grep -q "warning: .*pfull.ckpt: .*the run goes on" "$work/pfull.err" &&
  pass "a periodic checkpoint that cannot be written: a warning, the same outputs" ||
  fail "periodic checkpoint failure: status $status, same $same, $(head -2 "$work/pfull.err")"
# Folders a refused run made under .. are removed too.
(cd "$work" && "$bin" simulate --particles 10 --quiet --checkpoint /nonexistent/c --out dd1/../dd2 > /dev/null 2>&1)
status=$?
[ "$status" -eq 2 ] && [ ! -e "$work/dd1" ] && [ ! -e "$work/dd2" ] && pass "no folder left by a refused --out dd1/../dd2" ||
  fail "folders left by a refused --out dd1/../dd2"
# Interrupted while it thermalizes, without a checkpoint: nothing written, no folder left.
"$bin" simulate --particles 1500 --validate 10 --quiet --out "$work/tint" > /dev/null 2> "$work/tint.err" &
pid=$!
sleep 1
kill -INT "$pid"
wait "$pid"
status=$?
if grep -q "during thermalization" "$work/tint.err"; then
  [ "$status" -eq 130 ] && [ ! -e "$work/tint" ] && pass "interrupted in thermalization: no folder left" ||
    fail "interrupted in thermalization: status $status, folder $(ls -d "$work/tint" 2>/dev/null)"
else
  pass "interrupt reached aggregation first (nothing to check): $(cat "$work/tint.err")"
fi
# A resume into a new folder gets the files of the run before its checkpoint too (initial.csv,
# the snapshots taken), so the new folder is whole: analyze reads it, and it holds what the run
# without a break wrote.
B=(--particles 2000 --log-merges --snapshots-at-times 5,50 --snapshots-at-clusters 1500,10 --thermalize-collisions 0 --quiet)
"$bin" simulate "${B[@]}" --out "$work/rwhole" > /dev/null
"$bin" simulate "${B[@]}" --max-events 2000 --checkpoint "$work/rcut.ckpt" --out "$work/rcut" > /dev/null 2>&1
"$bin" resume "$work/rcut.ckpt" --quiet --out "$work/rnew" > /dev/null 2> "$work/rnew.err"
same=1
for f in initial.csv final.csv merges.csv snapshots/time_5.csv snapshots/time_50.xyz snapshots/clusters_001500.csv \
  snapshots/clusters_000010.xyz; do
  cmp -s "$work/rnew/$f" "$work/rwhole/$f" || same=0
done
[ "$same" -eq 1 ] && [ ! -s "$work/rnew.err" ] && "$bin" analyze "$work/rnew" > /dev/null 2>&1 &&
  pass "a resume into a new --out holds the whole run" || fail "a resume into a new --out: same $same, $(cat "$work/rnew.err")"
# ... and an existing empty folder reached through a new one (new/../keep) is not removed.
mkdir -p "$work/dots/keep"
(cd "$work/dots" && "$bin" simulate --particles 10 --quiet --checkpoint /nonexistent/c --out new/../keep > /dev/null 2>&1)
status=$?
[ "$status" -eq 2 ] && [ -d "$work/dots/keep" ] && [ ! -e "$work/dots/new" ] && pass "a refused --out new/../keep removes new, keeps keep" ||
  fail "--out new/../keep: $(ls "$work/dots")"
# A resume from another folder writes into the run's own folder (not into ./out there, which
# holds another run), and copies nothing onto it.
mkdir -p "$work/d1" "$work/d2"
C=(--particles 2000 --threads 1 --quiet --log-merges --snapshots-at-clusters 1000,10)
(cd "$work/d1" && "$bin" simulate "${C[@]}" --out whole > /dev/null &&
  "$bin" simulate "${C[@]}" --checkpoint c.ckpt --max-time 5000 > /dev/null 2>&1)
(cd "$work/d2" && "$bin" simulate "${C[@]}" --seed 9 > /dev/null && md5sum out/initial.csv > before.md5 &&
  "$bin" resume ../d1/c.ckpt --quiet > /dev/null 2> resume.err)
same=1
for f in initial.csv final.csv merges.csv snapshots/clusters_001000.csv snapshots/clusters_000010.xyz; do
  cmp -s "$work/d1/out/$f" "$work/d1/whole/$f" || same=0
done
[ "$same" -eq 1 ] && (cd "$work/d2" && md5sum -c --quiet before.md5) && [ ! -s "$work/d2/resume.err" ] &&
  pass "a resume from another folder writes the run's own folder" ||
  fail "a resume from another folder: same $same, $(cat "$work/d2/resume.err")"
expect_error "checkpoint-every without a checkpoint" simulate --particles 300 --checkpoint-every 5 --out "$work/e"
expect_error "speedup writes no merges.csv" speedup --particles 300 --log-merges --out "$work/e"
expect_error "speedup takes no --threads" speedup --particles 300 --threads 2 --out "$work/e"
grep -q "^fractal-ed: error: --threads is not a flag of speedup (it runs the scene at each count of --threads-list" "$work/err" &&
  pass "speedup --threads names its reason" || fail "speedup --threads: $(cat "$work/err")"
# A run refused for its input leaves no folder of its own behind.
expect_error "NaN in initial, new --out" simulate --initial "$work/nan.csv" --box-size 10 --out "$work/nanout"
[ ! -e "$work/nanout" ] && pass "a run refused for its --initial creates no folder" || fail "a refused run left --out"
printf 'x,y,vx,vy\n1,1,1e-300,0\n3,3,0,0\n' > "$work/tiny.csv"
expect_error "a speed whose square underflows" simulate --initial "$work/tiny.csv" --box-size 10 --out "$work/e"
# Whole numbers are decimal everywhere, and their errors say what is wanted.
"$bin" simulate --particles 010 --quiet --out "$work/n010" > /dev/null && grep -q '"particles": 10,' "$work/n010/summary.json" &&
  pass "--particles 010 is 10 particles" || fail "--particles 010"
expect_error "hex particles" simulate --particles 0x10 --out "$work/e"
"$bin" simulate --particles 1e3 --out "$work/e" 2>&1 | grep -q "must be a whole number from 1 to" &&
  pass "--particles 1e3 says a whole number is wanted" || fail "--particles 1e3 message"

# Snapshots: the configuration when 400 (the start), 100 and 2 clusters are left and at t = 5,
# in extended XYZ and CSV, listed in summary.json at the times of the merges that made them.
"$bin" simulate --particles 400 --packing-fraction 0.125 --snapshots-at-clusters 2,100,400 --snapshots-at-times 5,1e9 \
  --log-merges --out "$work/snap" > /dev/null 2> "$work/snap.err" && pass "snapshot run exits 0" ||
  fail "snapshot run exited $?"
grep -q "1 requested snapshot was not reached" "$work/snap.err" && pass "unreached snapshot warned: $(cat "$work/snap.err")" ||
  fail "no warning for the unreached snapshot: $(cat "$work/snap.err")"
for f in clusters_000400 clusters_000100 clusters_000002 time_5; do
  [ -s "$work/snap/snapshots/$f.xyz" ] && [ -s "$work/snap/snapshots/$f.csv" ] && pass "snapshots/$f written" ||
    fail "snapshots/$f missing"
done
ls "$work/snap/snapshots" | grep -q tmp && fail "temporary snapshot file left" || pass "no temporary snapshot files"
python3 - "$work/snap" <<'PY' && pass "snapshot files: headers, cluster counts, times" || fail "snapshot files"
import csv, json, shlex, sys
d = sys.argv[1]
s = json.load(open(d + "/summary.json"))
merges = list(csv.DictReader(open(d + "/merges.csv")))
listed = {e["csv"]: e for e in s["snapshots"]}
assert len(s["snapshots"]) == 4, s["snapshots"]
for name, clusters in (("clusters_000400", 400), ("clusters_000100", 100), ("clusters_000002", 2), ("time_5", None)):
    lines = open("%s/snapshots/%s.xyz" % (d, name)).read().splitlines()
    assert int(lines[0]) == 400 and len(lines) == 402, (name, lines[0], len(lines))
    header = dict(field.split("=", 1) for field in shlex.split(lines[1]))
    box = float(header["Lattice"].split()[0])
    assert header["Lattice"].split() == [repr(box), "0", "0", "0", repr(box), "0", "0", "0", "1"], header
    assert abs(box - s["box_size"]) == 0 and header["pbc"] == "T T F", header
    assert header["Properties"] == "species:S:1:pos:R:3:radius:R:1:cluster:I:1:velo:R:3", header
    rows = [line.split() for line in lines[2:]]
    assert all(len(r) == 9 and r[0] == "P" and r[3] == "0" and r[4] == "0.5" for r in rows)
    ids = {int(r[5]) for r in rows}
    assert int(header["clusters"]) == len(ids), (name, header["clusters"], len(ids))
    table = list(csv.DictReader(open("%s/snapshots/%s.csv" % (d, name))))
    assert list(table[0].keys()) == ["particle", "x", "y", "vx", "vy", "cluster"], table[0].keys()
    assert [int(t["particle"]) for t in table] == list(range(400))
    assert len({t["cluster"] for t in table}) == len(ids)
    assert all(t["x"] == r[1] and t["y"] == r[2] and t["cluster"] == r[5] for t, r in zip(table, rows))
    assert all(0 <= float(t["x"]) < box and 0 <= float(t["y"]) < box for t in table)
    entry = listed["snapshots/%s.csv" % name]
    assert entry["xyz"] == "snapshots/%s.xyz" % name and entry["clusters"] == len(ids)
    assert float(header["Time"]) == entry["time"], (header["Time"], entry["time"])
    if clusters is None:
        assert entry["time"] == 5.0 and entry["trigger"] == "time"
    else:
        assert len(ids) == clusters and entry["requested_clusters"] == clusters
        # 400 clusters: the start; otherwise the time of merge number 400 - clusters.
        expected = 0.0 if clusters == 400 else float(merges[400 - clusters - 1]["time"])
        assert entry["time"] == expected, (name, entry["time"], expected)
assert [e["csv"] for e in s["observables"]["snapshots"]] == [e["csv"] for e in s["snapshots"]]
PY
expect_error "zero snapshot clusters" simulate --snapshots-at-clusters 400,0 --out "$work/e"
expect_error "negative snapshot clusters" simulate --snapshots-at-clusters -3 --out "$work/e"
expect_error "fractional snapshot clusters" simulate --snapshots-at-clusters 1.5 --out "$work/e"
expect_error "non-numeric snapshot clusters" simulate --snapshots-at-clusters many --out "$work/e"
expect_error "empty snapshot cluster value" simulate --snapshots-at-clusters 400,,2 --out "$work/e"
expect_error "empty snapshot cluster list" simulate --snapshots-at-clusters "" --out "$work/e"
expect_error "snapshot clusters above 2^32" simulate --snapshots-at-clusters 5000000000 --out "$work/e"
expect_error "negative snapshot time" simulate --snapshots-at-times 1,-2 --out "$work/e"
expect_error "non-numeric snapshot time" simulate --snapshots-at-times soon --out "$work/e"
"$bin" simulate --snapshots-at-clusters 0 --out "$work/e" 2>&1 | grep -q -- "--snapshots-at-clusters" &&
  pass "snapshot flag error names the flag" || fail "snapshot flag error does not name the flag"

# Limits and validation mode.
"$bin" simulate --particles 2000 --thermalize-collisions 0 --max-time 5 --quiet --out "$work/limit" > /dev/null &&
  grep -q '"stop": "max_time"' "$work/limit/summary.json" && pass "--max-time stops the run" || fail "--max-time"
"$bin" simulate --particles 2000 --max-events 1000 --quiet --out "$work/limit2" > /dev/null 2> "$work/limit2.err" &&
  grep -q '"stop": "max_events"' "$work/limit2/summary.json" && pass "--max-events stops the run" || fail "--max-events"
# --quiet hides the progress display, not the warnings.
grep -q "warning: thermalization ended early (max_events)" "$work/limit2.err" &&
  grep -q "warning: aggregation ended with" "$work/limit2.err" && [ "$(wc -l < "$work/limit2.err")" -eq 2 ] &&
  pass "--quiet keeps the two warnings" || fail "--quiet warnings: $(cat "$work/limit2.err")"
expect_error "negative max-events" simulate --max-events -1 --out "$work/e"
"$bin" simulate --particles 500 --packing-fraction 0.2 --validate=10 --quiet --out "$work/valid" > /dev/null &&
  pass "--validate=10 run passes" || fail "--validate run"
expect_error "zero validate interval" simulate --validate=0 --out "$work/e"

# SIGINT during aggregation: status 130, one line, the state so far written.
"$bin" simulate --particles 400000 --thermalize-collisions 0 --quiet --out "$work/int" > /dev/null 2> "$work/int.err" &
pid=$!
for _ in $(seq 1 100); do aggregating "$work/int" && break; sleep 0.1; done
sleep 0.8
kill -INT "$pid"
wait "$pid"
status=$?
if [ "$status" -eq 130 ] && [ "$(wc -l < "$work/int.err")" -eq 1 ] && grep -q '"stop": "interrupted"' "$work/int/summary.json"; then
  pass "SIGINT: status 130, $(cat "$work/int.err")"
else
  fail "SIGINT: status $status, $(cat "$work/int.err")"
fi

# A run killed with SIGKILL leaves its staged files as NAME.tmp.PID; the next run into the
# folder says so in one warning and leaves them alone. Files of a running process, or with
# other names, are not counted.
"$bin" simulate --particles 400000 --thermalize-collisions 0 --quiet --out "$work/killed" > /dev/null 2>&1 &
pid=$!
for _ in $(seq 1 100); do aggregating "$work/killed" && break; sleep 0.1; done
kill -KILL "$pid"
wait "$pid" 2> /dev/null
left=$(ls "$work/killed" | grep -c "\.tmp\.$pid\$")
touch "$work/killed/notes.tmp.$$" "$work/killed/notes.tmp.x1" "$work/killed/.tmp.1"
"$bin" simulate --particles 200 --quiet --out "$work/killed" > /dev/null 2> "$work/killed.err"
status=$?
if [ "$status" -eq 0 ] && [ "$left" -ge 1 ] && [ "$(wc -l < "$work/killed.err")" -eq 1 ] &&
  grep -q "holds $left files\? that a killed run wrote but never put in place (such as $work/killed/[a-z.]*\.tmp\.$pid)" "$work/killed.err" &&
  [ "$(ls "$work/killed" | grep -c "\.tmp\.$pid\$")" -eq "$left" ] && [ -e "$work/killed/notes.tmp.$$" ]; then
  pass "leftovers of a killed run named once and kept: $(cat "$work/killed.err")"
else
  fail "leftovers of a killed run: status $status, $left left, $(cat "$work/killed.err")"
fi
"$bin" simulate --particles 200 --quiet --out "$work/clean" > /dev/null 2> "$work/clean.err"
[ ! -s "$work/clean.err" ] && pass "no leftover warning in a clean folder" || fail "clean folder: $(cat "$work/clean.err")"

# Ctrl-C with --checkpoint, then resume with another thread count: the hash of the run
# without a break. A damaged checkpoint is one clear line.
"$bin" simulate --particles 300000 --thermalize-collisions 0 --quiet --threads 1 --out "$work/whole" > /dev/null
"$bin" simulate --particles 300000 --thermalize-collisions 0 --quiet --threads 1 --checkpoint "$work/run.ckpt" \
  --out "$work/cut" > /dev/null 2> "$work/cut.err" &
pid=$!
for _ in $(seq 1 100); do aggregating "$work/cut" && break; sleep 0.1; done
sleep 0.8
kill -INT "$pid"
wait "$pid"
status=$?
grep -q "fractal-ed resume" "$work/cut.err" && [ "$status" -eq 130 ] && pass "SIGINT names the resume command" ||
  fail "SIGINT with checkpoint: status $status, $(cat "$work/cut.err")"
wall() { python3 -c "import json;w=json.load(open('$1/summary.json'))['wall_seconds'];print(w['$2'])"; }
cut_aggregate=$(wall "$work/cut" aggregate)
"$bin" resume "$work/run.ckpt" --threads 2 --quiet > /dev/null
# The resumed run's wall times cover both processes: its aggregation the interrupted one's
# and its own, its total at least that (the total was the resumed process's alone).
python3 -c "import sys; a, t, before = map(float, sys.argv[1:]); sys.exit(not (a > before and t >= a))" \
  "$(wall "$work/cut" aggregate)" "$(wall "$work/cut" total)" "$cut_aggregate" &&
  pass "a resumed run's wall times cover both processes" ||
  fail "resumed wall times: aggregate $(wall "$work/cut" aggregate), total $(wall "$work/cut" total), before $cut_aggregate"
h1=$(python3 -c "import json;print(json.load(open('$work/whole/summary.json'))['state_hash'])")
h2=$(python3 -c "import json;print(json.load(open('$work/cut/summary.json'))['state_hash'])")
[ "$h1" = "$h2" ] && pass "resume reproduces the uninterrupted hash" || fail "resume hash $h2 != $h1"
grep -q '"resumed": true' "$work/cut/summary.json" && pass "summary says resumed" || fail "resumed flag"
# A periodic checkpoint in the middle of the aggregation records the time it has run so far
# (it recorded the aggregation's time before it began: 0).
"$bin" simulate --particles 300000 --thermalize-collisions 0 --quiet --threads 1 --checkpoint "$work/every.ckpt" \
  --checkpoint-every 0.2 --out "$work/every" > /dev/null 2>&1 &
pid=$!
# (the checkpoint is renamed into place whole: read while the run goes on, up to a minute on
# a loaded machine)
ran=""
for _ in $(seq 1 600); do
  ran=$(grep -a -o '"aggregate_seconds":[0-9.e+-]*' "$work/every.ckpt" 2> /dev/null | cut -d: -f2)
  awk -v a="$ran" 'BEGIN { exit !(a + 0 > 0.1) }' && break
  sleep 0.1
done
kill -KILL "$pid" 2> /dev/null
wait "$pid" 2> /dev/null
ran=$(grep -a -o '"aggregate_seconds":[0-9.e+-]*' "$work/every.ckpt" | cut -d: -f2)
total=$(grep -a -o '"total_seconds":[0-9.e+-]*' "$work/every.ckpt" | cut -d: -f2)
python3 -c "import sys; a, t = map(float, sys.argv[1:]); sys.exit(not (a > 0.1 and t >= a))" "$ran" "$total" &&
  pass "a periodic checkpoint records the aggregation's time so far ($ran s of $total s)" ||
  fail "a periodic checkpoint's times: aggregate '$ran', total '$total'"
# A resume whose --max-time lies before the checkpoint's time runs nothing, and says so.
"$bin" simulate --particles 300 --max-time 20 --checkpoint "$work/t20.ckpt" --quiet --out "$work/t20" > /dev/null 2>&1
"$bin" resume "$work/t20.ckpt" --max-time 1 --quiet --out "$work/t20b" > /dev/null 2> "$work/t20b.err" &&
  grep -q "warning: the checkpoint is at time 20, past --max-time 1" "$work/t20b.err" &&
  pass "resume before the checkpoint's time warns" || fail "resume --max-time before the checkpoint: $(cat "$work/t20b.err")"
# Snapshots survive a stop and resume: the resumed run writes the ones not yet taken, the
# same files as a run without a break, and summary.json lists all of them.
"$bin" simulate --particles 3000 --thermalize-collisions 0 --quiet --snapshots-at-clusters 2000,100,2 \
  --out "$work/swhole" > /dev/null
"$bin" simulate --particles 3000 --thermalize-collisions 0 --quiet --snapshots-at-clusters 2000,100,2 \
  --checkpoint "$work/snap.ckpt" --max-events 10000 --out "$work/scut" > /dev/null 2>&1
before=$(ls "$work/scut/snapshots" 2>/dev/null | wc -l)
"$bin" resume "$work/snap.ckpt" --quiet > /dev/null
same=1
for f in "$work/swhole/snapshots/"*; do cmp -s "$f" "$work/scut/snapshots/$(basename "$f")" || same=0; done
listed=$(python3 -c "import json;print(len(json.load(open('$work/scut/summary.json'))['snapshots']))")
if [ "$same" -eq 1 ] && [ "$before" -eq 2 ] && [ "$listed" -eq 3 ]; then
  pass "snapshots across a stop and resume: same files, all three listed ($before files before the stop)"
else
  fail "snapshots across resume: same=$same, $before files before the stop, $listed listed"
fi
# The same during thermalization (the longest phase of large runs). Its 40 collisions a
# particle take about 3 s here (Release), so the interrupt at 0.5 s lands in thermalization;
# on a machine fast enough to reach aggregation first, the resume is still checked.
"$bin" simulate --particles 30000 --thermalize-collisions 40 --quiet --threads 1 --log-merges --out "$work/twhole" > /dev/null
"$bin" simulate --particles 30000 --thermalize-collisions 40 --quiet --threads 1 --log-merges \
  --checkpoint "$work/therm.ckpt" --out "$work/tcut" > /dev/null 2> "$work/tcut.err" &
pid=$!
sleep 0.5
kill -INT "$pid"
wait "$pid"
status=$?
if [ "$status" -eq 130 ] && grep -q "checkpoint" "$work/tcut.err"; then
  phase="after thermalization (machine too fast to interrupt it)"
  grep -q "during thermalization: the checkpoint is written" "$work/tcut.err" && phase="during thermalization"
  "$bin" resume "$work/therm.ckpt" --threads 2 --quiet > /dev/null
  cmp -s "$work/twhole/merges.csv" "$work/tcut/merges.csv" && cmp -s "$work/twhole/initial.csv" "$work/tcut/initial.csv" &&
    pass "interrupt $phase + resume: same initial.csv and merges.csv" || fail "resume after an interrupt $phase differs"
elif [ "$status" -eq 0 ]; then
  pass "the run finished before the interrupt (machine too fast for this check)"
else
  fail "thermalization interrupt: status $status, $(cat "$work/tcut.err")"
fi
head -c 1000 "$work/run.ckpt" > "$work/short.ckpt"
expect_error "truncated checkpoint" resume "$work/short.ckpt"
expect_error "not a checkpoint" resume "$work/nan.csv"

# speedup: same hash at each thread count, table and plot written.
if "$bin" speedup --particles 500 --packing-fraction 0.3 --threads-list 1,2,3 --quiet --out "$work/speed" > "$work/speed.out"; then
  pass "speedup exits 0"
else
  fail "speedup exited $?"
fi
[ "$(wc -l < "$work/speed/speedup.csv")" -eq 4 ] && pass "speedup.csv has 3 rows" || fail "speedup.csv rows"
head -1 "$work/speed/speedup.csv" | grep -q "threads,thermalize_seconds,aggregate_seconds,total_seconds,speedup,efficiency" &&
  pass "speedup.csv header" || fail "speedup.csv header"
# Each row names the scene it timed (and the machine's thread count).
head -1 "$work/speed/speedup.csv" | grep -q ",runs,particles,box_size,packing_fraction,seed,lattice,hardware_threads$" &&
  [ "$(cut -d, -f12,15,16 "$work/speed/speedup.csv" | sort -u | tr '\n' ' ')" = "500,1,square particles,seed,lattice " ] &&
  pass "speedup.csv names the scene" || fail "speedup.csv scene: $(cut -d, -f12- "$work/speed/speedup.csv" | tr '\n' ' ')"
[ -s "$work/speed/speedup.png" ] && pass "speedup.png drawn" || fail "speedup.png missing"
grep -q "for every thread count" "$work/speed.out" && pass "speedup reports equal hashes" || fail "speedup report"
expect_error "bad threads list" speedup --threads-list 1,0 --out "$work/e"
# --repeat: every round is checked and counted, one row per thread count.
"$bin" speedup --particles 300 --packing-fraction 0.2 --threads-list 1,2 --repeat 3 --out "$work/speed3" \
  > "$work/speed3.out" 2> "$work/speed3.err" && [ "$(wc -l < "$work/speed3/speedup.csv")" -eq 3 ] &&
  [ "$(grep -c "round" "$work/speed3.err")" -eq 6 ] && [ "$(tail -1 "$work/speed3/speedup.csv" | cut -d, -f11)" = 3 ] &&
  grep -q "fastest of 3 runs" "$work/speed3.out" && pass "speedup --repeat 3" || fail "speedup --repeat 3"
expect_error "bad repeat" speedup --repeat 0 --out "$work/e"
# The plot script gets --out as it is, through no shell: quotes and $(...) are only a name.
odd="$work/sp'\$(touch $work/PWNED)'"
"$bin" speedup --particles 200 --packing-fraction 0.05 --quiet --out "$odd" > /dev/null 2> "$work/odd.err" &&
  [ -s "$odd/speedup.png" ] && [ ! -e "$work/PWNED" ] && [ ! -s "$work/odd.err" ] &&
  pass "speedup --out with quotes and \$(...) draws its plot and runs nothing" ||
  fail "speedup --out with quotes: $(cat "$work/odd.err")"
mkdir -p "$work/pngdir/speedup.png"
expect_error "speedup.png is a folder" speedup --particles 10 --out "$work/pngdir"

# --help documents every flag, in plain text.
help=$("$bin" simulate --help)
LC_ALL=C grep -q '[[:cntrl:]]' <<< "$(tr -d '\n\t' <<< "$help")" && fail "help has control bytes" || pass "help is plain text"
"$bin" simulate --lattice HEXAGONAL --particles 50 --packing-fraction 0.5 --thermalize-collisions 0 --quiet \
  --out "$work/hex" > /dev/null && grep -q '"lattice": "hexagonal"' "$work/hex/summary.json" &&
  pass "--lattice HEXAGONAL accepted" || fail "--lattice HEXAGONAL"
grep -q -- "--validate \[=EVERY\]" <<< "$help" && pass "help shows --validate [=EVERY], not a default" ||
  fail "help of --validate"
grep -q "18446744073709551615" <<< "$help" && fail "help prints 2^64 - 1 in digits" || pass "help has no 20-digit ranges"
for flag in --max-time --max-events --validate --snapshots-at-clusters --snapshots-at-times; do
  grep -q -- "$flag" <<< "$help" && pass "help shows $flag" || fail "help lacks $flag"
done
for flag in --particles --packing-fraction --box-size --seed --lattice --thermalize-collisions --initial --threads \
  --out --log-merges --quiet; do
  grep -q -- "$flag" <<< "$help" && pass "help shows $flag" || fail "help lacks $flag"
done

echo "$((failures == 0 ? 1 : 0)) passed, $failures failed" > /dev/null
[ "$failures" -eq 0 ] && echo "cli_test: all passed" || echo "cli_test: $failures failed"
exit $((failures > 0))
