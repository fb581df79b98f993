#!/usr/bin/env bash
# The Python tools as a user runs them: tools/paper-figures at a tiny size (every output
# written, finished runs reused, an interrupted run run again, bad arguments one line and exit
# status 2) and tools/plot-speedup (a PNG from a CSV, one-line errors, no temporary left).
set -u
bin=$(realpath "$1")
root=$(cd "$(dirname "$0")/.." && pwd)
source "$(dirname "$0")/cli_helpers.sh"

# One line on stderr and exit status 2 from a tool (expect_error runs fractal-ed itself).
expect_tool_error() {
  local what=$1; shift
  "$@" > /dev/null 2> "$work/err"
  local status=$?
  if [ "$status" -eq 2 ] && [ "$(wc -l < "$work/err")" -eq 1 ]; then
    pass "$what: $(cat "$work/err")"
  else
    fail "$what: status $status, $(wc -l < "$work/err") lines: $(cat "$work/err")"
  fi
}

pf=("$root/tools/paper-figures" --binary "$bin" --particles 200 --seeds 1 --densities 0.0078,0.1)
if "${pf[@]}" "$work/figs" > "$work/pf1.log" 2>&1; then pass "paper-figures runs"; else fail "paper-figures: $(tail -3 "$work/pf1.log")"; fi
missing=""
for f in fig1.png fig2.png energy.png fig3.png fig4.png speed_accuracy.png RESULTS.md fig2.csv fig4.csv; do
  [ -s "$work/figs/$f" ] || missing="$missing $f"
done
[ -z "$missing" ] && pass "every figure, CSV and RESULTS.md written" || fail "missing:$missing"
find "$work/figs" -name "*.tmp*" | grep -q . && fail "temporary files left: $(find "$work/figs" -name "*.tmp*")" ||
  pass "no temporary files"
python3 - "$work/figs/fig4.csv" <<'PY' && pass "fig4.csv reads with the csv module" || fail "fig4.csv"
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
assert [float(r["nu"]) for r in rows] == [0.0078, 0.1] and all(1.0 < float(r["d_f"]) < 2.2 for r in rows), rows
PY

# A second call reuses every run; one whose summary says it was interrupted is run again.
"${pf[@]}" "$work/figs" > "$work/pf2.log" 2>&1
grep -q "^0 runs simulated" "$work/figs/RESULTS.md" && pass "a second call reuses every run" ||
  fail "second call: $(grep "runs simulated" "$work/figs/RESULTS.md")"
summary="$work/figs/runs/N200_nu0.1_seed1/summary.json"
python3 - "$summary" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
s["stop"] = "interrupted"
json.dump(s, open(sys.argv[1], "w"))
PY
"${pf[@]}" "$work/figs" > "$work/pf3.log" 2>&1
grep -q "^1 runs simulated" "$work/figs/RESULTS.md" && grep -q '"stop": "done"' "$summary" &&
  pass "an interrupted run is run again, not reused" || fail "interrupted run: $(grep "runs simulated" "$work/figs/RESULTS.md")"

# Another build (here the same binary with one more byte: another SHA-256) reuses none of them.
cp "$bin" "$work/other-build" && printf x >> "$work/other-build"
"$root/tools/paper-figures" --binary "$work/other-build" "${pf[@]:3}" "$work/figs" > "$work/pf4.log" 2>&1
grep -q "^[1-9][0-9]* runs simulated, 0 reused" "$work/figs/RESULTS.md" &&
  pass "another build's runs are not reused" || fail "another build: $(grep "runs simulated" "$work/figs/RESULTS.md")"

expect_tool_error "paper-figures --particles 1" "${pf[@]:0:3}" --particles 1 "$work/e"
expect_tool_error "paper-figures bad density" "${pf[@]:0:3}" --densities 0.1,x "$work/e"
expect_tool_error "paper-figures density above packing" "${pf[@]:0:3}" --densities 0.95 "$work/e"
expect_tool_error "paper-figures --threads 0" "${pf[@]:0:3}" --threads 0 "$work/e"
expect_tool_error "paper-figures missing binary" "$root/tools/paper-figures" --binary "$work/nope" "$work/e"
expect_tool_error "paper-figures output under a file" "${pf[@]}" /dev/null/x
[ ! -e "$work/e" ] && pass "refused calls make no folder" || fail "refused calls made $work/e"

# plot-speedup.
printf 'threads,speedup,efficiency,amdahl_limit\n1,1,1,1\n2,1.9,0.95,1.9\n' > "$work/s.csv"
"$root/tools/plot-speedup" "$work/s.csv" "$work/s.png" && [ -s "$work/s.png" ] && pass "plot-speedup draws" ||
  fail "plot-speedup"
"$root/tools/plot-speedup" --help > "$work/help.txt" && grep -q "usage: tools/plot-speedup" "$work/help.txt" && pass "plot-speedup --help" || fail "plot-speedup --help"
expect_tool_error "plot-speedup missing CSV" "$root/tools/plot-speedup" "$work/none.csv" "$work/x.png"
echo "a,b" > "$work/ab.csv"
expect_tool_error "plot-speedup CSV without rows" "$root/tools/plot-speedup" "$work/ab.csv" "$work/x.png"
printf 'threads,speedup\n1,1\n' > "$work/cols.csv"
expect_tool_error "plot-speedup missing columns" "$root/tools/plot-speedup" "$work/cols.csv" "$work/x.png"
expect_tool_error "plot-speedup unwritable PNG" "$root/tools/plot-speedup" "$work/s.csv" /dev/null/x.png
ls "$work" | grep -q "tmp" && fail "plot-speedup left a temporary" || pass "plot-speedup leaves no temporary"

[ "$failures" -eq 0 ] && echo "tools_test: all passed" || echo "tools_test: $failures failed"
exit $((failures > 0))
