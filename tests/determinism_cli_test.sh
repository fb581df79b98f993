#!/usr/bin/env bash
# Every output file is byte-identical for any --threads and for either --gas-filter-lanes
# (summary.json after dropping the fields that are meant to differ: threads, wall times, peak
# memory, the elastic phase's strips, rounds and filter lanes, and work counters), the
# snapshots and the observables in summary.json included. The elastic phase runs in as many
# strips as threads (at most 6 here: 54 rows of cells, 8 a strip).
set -u
bin=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
failures=0
for t in 1 2 3 4 8 2l; do
  lanes=()
  [ "$t" = 2l ] && lanes=(--gas-filter-lanes 2)  # two threads, the filter two lanes wide
  "$bin" simulate --particles 3000 --packing-fraction 0.4 --seed 3 --thermalize-collisions 5 --threads "${t%l}" \
    --gas-strips "${t%l}" ${lanes[@]+"${lanes[@]}"} --log-merges --snapshots-at-clusters 3000,300,5 --snapshots-at-times 2.5 --quiet --out "$work/t$t" > /dev/null ||
    { echo "FAIL: run with $t threads"; exit 1; }
  python3 - "$work/t$t/summary.json" > "$work/t$t/summary.stable.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
for k in ("threads", "wall_seconds", "peak_rss_bytes", "bytes_per_particle", "gas_strips", "gas_filter_lanes"):
    s.pop(k)
for phase in s["counters"].values():
    phase.pop("parallel_predictions")
    phase.pop("node_pairs")  # work counter: shared pruning bounds make it vary with timing
print(json.dumps(s, indent=1, sort_keys=True))
PY
done
# The two-lane run is a comparison only where the others ran four lanes (a CPU with AVX).
lanes_of() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['gas_filter_lanes'])" "$1/summary.json"; }
if [ "$(lanes_of "$work/t2l")" = 2 ] && [ "$(lanes_of "$work/t1")" = 4 ]; then
  echo "ok: the runs filtered four lanes wide, the 2l run two"
else
  echo "note: filter lanes $(lanes_of "$work/t1") and $(lanes_of "$work/t2l"): this CPU runs two lanes only, so the 2l run compares two with two"
fi
for t in 2 3 4 8 2l; do
  with="$t threads"
  [ "$t" = 2l ] && with="2 threads and a two-lane filter"
  for f in initial.csv final.csv timeseries.csv merges.csv summary.stable.json snapshots/clusters_003000.xyz \
    snapshots/clusters_000300.xyz snapshots/clusters_000005.xyz snapshots/clusters_000005.csv snapshots/time_2.5.xyz; do
    if cmp -s "$work/t1/$f" "$work/t$t/$f"; then echo "ok: $f identical with $with"; else
      echo "FAIL: $f differs between 1 thread and $with"; failures=$((failures + 1)); fi
  done
done
exit $((failures > 0))
