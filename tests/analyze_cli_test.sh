#!/usr/bin/env bash
# `fractal-ed analyze` as a user meets it: on a finished run it writes analysis.json and
# mass_radius.csv, byte-identical when repeated; on a run stopped early it also fits the
# mass-radius relation; every bad input gives exit status 2 and one line naming the file.
set -u
bin=$1
source "$(dirname "$0")/cli_helpers.sh"

"$bin" simulate --particles 900 --packing-fraction 0.02 --quiet --threads 1 --out "$work/run" > /dev/null ||
  fail "simulate exited $?"
if "$bin" analyze "$work/run" --centres 8 --seed 3 > "$work/stdout"; then pass "analyze exits 0"; else fail "analyze exited $?"; fi
for f in analysis.json mass_radius.csv; do
  [ -s "$work/run/$f" ] && pass "$f written" || fail "$f missing"
done
grep -q "Fractal dimension" "$work/stdout" && pass "paragraph on stdout" || fail "no paragraph on stdout"
head -1 "$work/run/mass_radius.csv" |
  grep -qx "r,mean_count,std_count,inner_mean_count,inner_std_count,outer_mean_count,outer_std_count" &&
  pass "mass_radius.csv header" || fail "mass_radius.csv header"
ls "$work/run" | grep -q tmp && fail "temporary file left" || pass "no temporary files"
python3 - "$work/run/analysis.json" <<'PY' && pass "analysis.json fields" || fail "analysis.json fields"
import json, sys
a = json.load(open(sys.argv[1]))
fd = a["fractal_dimension"]
assert fd["cluster_size"] == 900 and fd["centres"] == 8 and fd["seed"] == 3, fd
assert len(fd["centre_indices"]) == 8 and fd["contact_components"] == 1
assert 1.2 < fd["d_f"] < 2.0 and fd["error"] > 0, fd["d_f"]
for part in ("inner_third", "outer_third"):
    assert 1.0 < fd[part]["d_f"] < 2.2, (part, fd[part])
assert fd["periodic"]["distances"] == "periodic"
assert len(fd["fit_range"]) == 2 and fd["fit_points"] == len(fd["radii"]) - 2
assert 0.5 < a["mean_cluster_size"]["z"] < 1.5 and 0.5 < a["kinetic_energy"]["delta"] < 2.5
assert a["cluster_mass_radius"]["d_f"] is None  # one cluster left: nothing to fit
assert fd["too_small"] is False and fd["centres_used"] == 8
PY
# A cluster under 100 particles is flagged too small (its numbers kept), and K above its size
# uses each particle once: centres_used says how many.
"$bin" simulate --particles 4000 --packing-fraction 0.01 --seed 7 --max-events 3000 --quiet --out "$work/small" \
  > /dev/null 2>&1
"$bin" analyze "$work/small" --centres 50 > "$work/small.out"
grep -q "Fractal dimension: too small for d_f (under 100 particles)\." "$work/small.out" && ! grep -q "Fractal dimension d_f" "$work/small.out" &&
  pass "analyze's banner says too small" || fail "analyze banner for a small cluster: $(cat "$work/small.out")"
python3 - "$work/small/analysis.json" <<'PY' && pass "a small cluster is flagged too_small" || fail "too_small flag"
import json, sys
fd = json.load(open(sys.argv[1]))["fractal_dimension"]
assert fd["cluster_size"] < 50 and fd["too_small"] is True, fd
assert fd["centres"] == 50 and fd["centres_used"] == fd["cluster_size"] == len(fd["centre_indices"]), fd
PY
cp "$work/run/analysis.json" "$work/first.json"
"$bin" analyze "$work/run" --centres 8 --seed 3 > /dev/null
cmp -s "$work/run/analysis.json" "$work/first.json" && pass "analysis.json repeats byte for byte" ||
  fail "analysis.json differs between runs"
# final.csv as other tools write it: a UTF-8 byte order mark, quoted header names, '+' signs.
cp -r "$work/run" "$work/bom"
python3 - "$work/bom/final.csv" <<'PY'
import sys
path = sys.argv[1]
lines = open(path).read().splitlines()
header = ",".join('"%s"' % name for name in lines[0].split(","))
rows = [",".join(("+" + f if i in (1, 2) and not f.startswith("-") else f) for i, f in enumerate(l.split(","))) for l in lines[1:]]
open(path, "w", encoding="utf-8-sig").write("\r\n".join([header] + rows) + "\r\n")
PY
"$bin" analyze "$work/bom" --centres 8 --seed 3 > /dev/null 2> "$work/bom.err" &&
  cmp -s "$work/bom/analysis.json" "$work/first.json" && pass "final.csv with BOM, quoted header and '+' reads the same" ||
  fail "final.csv with BOM/quotes/plus: $(cat "$work/bom.err")"


# An output it cannot write is found before it writes the other: the earlier pair stays.
cp -r "$work/run" "$work/blocked" && rm "$work/blocked/analysis.json" && mkdir "$work/blocked/analysis.json"
cp "$work/blocked/mass_radius.csv" "$work/mass_radius.before"
expect_error "analysis.json is a folder" analyze "$work/blocked" --centres 3 --seed 5
cmp -s "$work/blocked/mass_radius.csv" "$work/mass_radius.before" && pass "mass_radius.csv kept when analysis.json cannot be" ||
  fail "mass_radius.csv replaced by a failing analyze"

# With the default --centres and --seed, analyze recomputes from the files exactly what simulate
# put under "observables" in summary.json, the mass-radius fits of the snapshots included.
"$bin" simulate --particles 3000 --packing-fraction 0.0078 --quiet --threads 1 --snapshots-at-clusters 100,20 \
  --out "$work/snap" > /dev/null || fail "snapshot simulate exited $?"
"$bin" analyze "$work/snap" > /dev/null || fail "analyze of the snapshot run exited $?"
python3 - "$work/snap" <<'PY' && pass "summary observables equal analysis.json" || fail "summary observables differ"
import json, sys
s = json.load(open(sys.argv[1] + "/summary.json"))
a = json.load(open(sys.argv[1] + "/analysis.json"))
o = s["observables"]
for key in ("fractal_dimension", "cluster_mass_radius", "scaling_range_rule", "mean_cluster_size", "kinetic_energy",
            "snapshots"):
    assert o[key] == a[key], key
assert [e["clusters"] for e in a["snapshots"]] == [100, 20]
m = a["snapshots"][0]["cluster_mass_radius"]
assert m["d_f"] is not None and m["clusters"] >= 5 and 1.1 < m["d_f"] < 2.0, m
PY
# clusters.csv holds what each mass-radius fit was made from: refitting its in_fit rows of a
# snapshot by least squares in log-log gives that snapshot's d_f.
python3 - "$work/snap" <<'PY' && pass "clusters.csv refits to the snapshots' d_f" || fail "clusters.csv"
import csv, json, math, sys
a = json.load(open(sys.argv[1] + "/analysis.json"))
rows = list(csv.DictReader(open(sys.argv[1] + "/clusters.csv")))
assert list(rows[0].keys()) == ["configuration", "cluster", "size", "radius_of_gyration", "wraps_around", "in_fit"]
final = [r for r in rows if r["configuration"] == "final.csv"]
assert len(final) == 1 and int(final[0]["size"]) == 3000 and final[0]["in_fit"] == "0", final  # one cluster: no fit
for snap in a["snapshots"]:
    mine = [r for r in rows if r["configuration"] == snap["csv"]]
    assert len(mine) == snap["clusters"] and sum(int(r["size"]) for r in mine) == 3000, (snap["csv"], len(mine))
    fit = [(math.log(float(r["radius_of_gyration"])), math.log(int(r["size"]))) for r in mine if r["in_fit"] == "1"]
    m = snap["cluster_mass_radius"]
    if m["d_f"] is None:  # no fit made: no cluster is in one
        assert not fit, (snap["csv"], len(fit))
        continue
    assert len(fit) == m["clusters"], (len(fit), m)
    mx = sum(x for x, _ in fit) / len(fit)
    my = sum(y for _, y in fit) / len(fit)
    slope = sum((x - mx) * (y - my) for x, y in fit) / sum((x - mx) ** 2 for x, _ in fit)
    assert abs(slope - m["d_f"]) < 1e-9, (slope, m["d_f"])
PY

# A run stopped while many clusters are left: the mass-radius fit over them.
"$bin" simulate --particles 3000 --packing-fraction 0.0078 --quiet --threads 1 --max-time 5000 --out "$work/early" \
  > /dev/null || fail "early simulate exited $?"
"$bin" analyze "$work/early" > /dev/null || fail "analyze of the early run exited $?"
python3 - "$work/early/analysis.json" <<'PY' && pass "mass-radius over clusters" || fail "mass-radius over clusters"
import json, sys
m = json.load(open(sys.argv[1]))["cluster_mass_radius"]
assert m["d_f"] is not None and m["clusters"] >= 5 and 1.1 < m["d_f"] < 2.0, m
PY

# Bad input: status 2 and one line on stderr.
expect_error "missing directory" analyze "$work/nope"
mkdir "$work/bad"
expect_error "missing summary.json" analyze "$work/bad"
cp "$work/run/summary.json" "$work/run/timeseries.csv" "$work/bad/"
expect_error "missing final.csv" analyze "$work/bad"
mkdir -p "$work/bad/final.csv"
"$bin" analyze "$work/bad" 2>&1 | grep -q "final.csv: is a directory" && pass "final.csv a folder is said so" ||
  fail "final.csv a folder: $("$bin" analyze "$work/bad" 2>&1)"
rmdir "$work/bad/final.csv"
{ head -3 "$work/run/final.csv"; echo "2,1.5,oops,0"; } > "$work/bad/final.csv"
expect_error "non-numeric field" analyze "$work/bad"
printf 'id,x,y\n0,1,1\n' > "$work/bad/final.csv"
expect_error "missing column" analyze "$work/bad"
head -4 "$work/run/final.csv" > "$work/bad/final.csv"
expect_error "row count against summary.json" analyze "$work/bad"
echo '{"box_size": ' > "$work/bad/summary.json"
expect_error "malformed summary.json" analyze "$work/bad"
echo '{"particles": 2}' > "$work/bad/summary.json"
printf 'id,x,y,cluster\n0,1,1,0\n1,2,1,0\n' > "$work/bad/final.csv"
expect_error "summary.json without box_size" analyze "$work/bad"
echo '{"particles": 2, "box_size": 10}' > "$work/bad/summary.json"
printf 'id,x,y,cluster\n0,1,1,0\n1,2,1,5\n' > "$work/bad/final.csv"
expect_error "cluster id out of range" analyze "$work/bad"
printf 'id,x,y,cluster\n0,1,1,0\n0,2,1,0\n' > "$work/bad/final.csv"
expect_error "duplicate id" analyze "$work/bad"
printf 'id,x,y,cluster\n0,1,1,0\n1,2,1,0\n' > "$work/bad/final.csv"
printf 'time,clusters\n0,2\n' > "$work/bad/timeseries.csv"
expect_error "timeseries.csv without a column" analyze "$work/bad"
expect_error "--centres 0" analyze "$work/run" --centres 0
cp -r "$work/snap" "$work/badsnap"
rm "$work/badsnap/snapshots/clusters_000020.csv"
expect_error "missing snapshot file" analyze "$work/badsnap"

if [ "$failures" -eq 0 ]; then echo "all analyze checks passed"; else echo "$failures analyze checks failed"; exit 1; fi
