#!/usr/bin/env bash
# The benchmark programs and scripts at tiny sizes, so that they keep running as their
# documentation says (CI never times them; bench/RESULTS.md holds the timings): every
# family of engine_bench that issue 3 asks for is listed and runs, gas_segment and
# load_latency print their one line, bench/scaling.py prints its tables and puts them into a
# RESULTS.md, and bench/plot_scaling.py draws them.
# Usage: bench_smoke_test.sh FRACTAL_ED ENGINE_BENCH GAS_SEGMENT LOAD_LATENCY
set -u
bin=$(realpath "$1")
engine_bench=$2
gas_segment=$3
load_latency=$4
root=$(cd "$(dirname "$0")/.." && pwd)
source "$(dirname "$0")/cli_helpers.sh"

# The families and sizes issue 3 names: the contact-time kernel, the narrow phase at S = 10 …
# 10^5, the event queue at 10^6 events, the broad-phase refresh (and the gas's calendar).
"$engine_bench" --benchmark_list_tests > "$work/list" 2>&1
missing=""
for name in BM_ContactTime BM_ContactTimeHit BM_NarrowPhase/10 BM_NarrowPhase/100000 BM_EventQueuePushPop/1000000 \
  BM_BroadPhaseRefresh/1000000 BM_ParticleEventCalendarUpdate/1000000 BM_RepredictMergedCluster/10/1/real_time; do
  grep -qx "$name" "$work/list" || missing="$missing $name"
done
[ -z "$missing" ] && pass "engine_bench lists the families asked for" || fail "engine_bench lacks:$missing"
# Each small family once, briefly (the four- and eight-lane filters may skip themselves on a CPU
# without AVX or AVX-512).
filter='BM_ContactTime|BM_ContactFilter|BM_NarrowPhase/(10|100)$|BM_EventQueuePushPop|BM_BroadPhaseRefresh/10000$'
filter="$filter|BM_ParticleEventCalendarUpdate|BM_RepredictMergedCluster/10/1/|BM_ElasticGas/10000/78/2/"
if "$engine_bench" --benchmark_filter="$filter" --benchmark_min_time=0.01 > "$work/bench" 2>&1; then
  ran=$(grep -c "^BM_" "$work/bench")
  errors=$(grep "ERROR OCCURRED" "$work/bench" | grep -Evc "no (four|eight) lanes here")
  [ "$ran" -ge 10 ] && [ "$errors" -eq 0 ] && pass "engine_bench runs $ran benchmarks" ||
    fail "engine_bench: $ran ran, $errors errors: $(grep -m3 ERROR "$work/bench")"
else
  fail "engine_bench exited $?: $(tail -3 "$work/bench")"
fi

"$gas_segment" 2000 0.0078 4096 20000 > "$work/segment" 2>&1 &&
  grep -Eq "^[0-9.]+ s for 20000 events, [0-9.]+ ns/event, [0-9]+ collisions$" "$work/segment" &&
  pass "gas_segment prints its line" || fail "gas_segment: $(cat "$work/segment")"
# The same segment through the four- and two-lane filters: the same collisions.
for lanes in 4 2; do
  "$gas_segment" --filter-lanes $lanes 2000 0.0078 4096 20000 > "$work/segment$lanes" 2>&1 &&
    [ "$(cut -d, -f3 "$work/segment$lanes")" = "$(cut -d, -f3 "$work/segment")" ] &&
    pass "gas_segment --filter-lanes $lanes: the same collisions" ||
    fail "gas_segment --filter-lanes $lanes: $(cat "$work/segment$lanes") against $(cat "$work/segment")"
done
"$gas_segment" 2000 0.0078 100 20000 > /dev/null 2> "$work/err"
[ $? -eq 2 ] && grep -q "multiple of 4096" "$work/err" && pass "gas_segment refuses a SKIP off the grid" ||
  fail "gas_segment SKIP: $(cat "$work/err")"
"$load_latency" 1 > "$work/latency" 2>&1 && [ "$(grep -c . "$work/latency")" -ge 1 ] &&
  pass "load_latency prints a line: $(tail -1 "$work/latency")" || fail "load_latency: $(cat "$work/latency")"

# scaling.py: one table a packing fraction, with the machine, date, binary and command, and
# --results puts them into a RESULTS.md as its newest section; plot_scaling.py draws both series.
printf '# Measured results\n\nIntro.\n\n## An older section\n\nOld.\n' > "$work/RESULTS.md"
if "$root/bench/scaling.py" --binary "$bin" --sizes 200,300 --packing-fraction 0.0078,0.78 --results "$work/RESULTS.md" \
  --title "Smoke" > "$work/scaling.md" 2> "$work/scaling.err"; then
  pass "scaling.py runs"
else
  fail "scaling.py: $(cat "$work/scaling.err")"
fi
python3 - "$work/scaling.md" "$work/RESULTS.md" "$bin" <<'PY' && pass "scaling.py's tables and RESULTS.md section" ||
import hashlib, sys
table, results, binary = (open(p).read() if i < 2 else p for i, p in enumerate(sys.argv[1:]))
for key in ("Machine: ", "Date: 2", "Binary: ", "Command: `bench/scaling.py --binary"):
    assert key in table, key
assert hashlib.sha256(open(binary, "rb").read()).hexdigest()[:16] in table
assert table.count("Series ν = ") == 2 and "| 200 |" in table and "| 300 |" in table
assert "| hexagonal |" in table and "| square |" in table  # 200 at 0.78 needs the hexagonal lattice
assert results.index("## Smoke (bench/scaling.py, ") < results.index("## An older section") and table in results
PY
  fail "scaling.py's output: $(head -c 600 "$work/scaling.md")"
"$root/bench/plot_scaling.py" "$work/scaling.md" --out "$work/scaling.png" 2> "$work/err" && [ -s "$work/scaling.png" ] &&
  pass "plot_scaling.py draws the tables" || fail "plot_scaling.py: $(cat "$work/err")"
# A run that fails: the error, exit status 1, the tables of the runs before it kept.
"$root/bench/scaling.py" --binary "$bin" --sizes 200,2000000000 --packing-fraction 0.0078 > "$work/partial.md" 2> "$work/err"
status=$?
[ "$status" -eq 1 ] && grep -q "| 200 |" "$work/partial.md" && grep -q "the tables hold the 1 run(s) finished" "$work/err" &&
  pass "a failing run keeps the finished rows" || fail "scaling.py failing run: status $status, $(cat "$work/err")"

[ "$failures" -eq 0 ] && echo "bench_smoke_test: all passed" || echo "bench_smoke_test: $failures failed"
[ "$failures" -eq 0 ]
