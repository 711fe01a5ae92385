#!/usr/bin/env bash
# Batch throughput on a generated flight: pairs/s with --jobs 1 and --jobs 2, the share of time
# in decode / fuse / encode, and what fusion adds to a decode + encode-only run of the same flight.
# Usage: scripts/batch-bench.sh [CAPTURES=60] [SIZES=640x512:1920x1080] [BACKEND=cpu] [FORMAT=jpg]
# Environment: ROUNDS=N repeats every run N times (interleaved) and reports medians;
# BASELINE=path/to/irfuse also runs that binary (e.g. a build of an older commit), interleaved
# with this tree's, so a before/after comparison shares the machine's load.
set -euo pipefail
cd "$(dirname "$0")/.."
captures=${1:-60}
sizes=${2:-640x512:1920x1080}
backend=${3:-cpu}
format=${4:-jpg}
rounds=${ROUNDS:-1}
cargo build --release --quiet --bin irfuse --example synth_flight
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
target/release/examples/synth_flight "$work/flight" "$captures" "$sizes" >/dev/null
f="$work/flight"
common=(--thermal "$f/thermal" --rgb "$f/rgb" --thermal-times "$f/thermal.csv" --rgb-times "$f/rgb.csv"
        --backend "$backend" --format "$format" --no-html --thumb-width 0 --force)
bins=()
if [[ -n "${BASELINE:-}" ]]; then
  cp "$BASELINE" "$work/baseline"
  bins+=(baseline)
fi
cp target/release/irfuse "$work/this-tree"
bins+=(this-tree)
runs=("jobs 1|--jobs 1" "jobs 2|--jobs 2" "jobs 2, no fusion metrics|--jobs 2 --no-metrics"
      "jobs 2, decode + encode only|--jobs 2 --io-only")
for r in $(seq "$rounds"); do
  for b in "${bins[@]}"; do
    for spec in "${runs[@]}"; do
      name=${spec%%|*}
      read -r -a args <<<"${spec#*|}"
      "$work/$b" batch "${common[@]}" --out "$work/out" --json "$work/$b-$name-$r.json" \
        "${args[@]}" >/dev/null 2>&1 || true
      if [[ "$name" == "jobs 1" ]]; then
        # Per-pair stage times from the run's fuse reports (medians over the pairs).
        python3 - "$work/out/run.sqlite" >"$work/$b-stages-$r.json" <<'PY' || true
import json, sqlite3, statistics as st, sys
rows = sqlite3.connect(sys.argv[1]).execute(
    "SELECT decode_ms, encode_ms, report FROM pairs WHERE status = 'done'").fetchall()
t = [(r[0], r[1], json.loads(r[2])["timings_ms"]) for r in rows]
m = lambda f: st.median(f(*x) for x in t) if t else 0
print(json.dumps({
    "decode": m(lambda d, e, x: d),
    "features": m(lambda d, e, x: x["detect"] + x["describe"]),
    "matching + RANSAC": m(lambda d, e, x: x["match"] + x["homography"]),
    "warp + blend": m(lambda d, e, x: x["warp_blend"]),
    "metrics": m(lambda d, e, x: x["metrics"]),
    "encode + write": m(lambda d, e, x: e),
}))
PY
      fi
    done
  done
done
echo "flight: $captures captures, $sizes, backend $backend, composites .$format, $(nproc) cores," \
     "$rounds round(s), load average $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$work" "$rounds" "${bins[@]}" <<'PY'
import json, os, statistics as st, sys
work, rounds, bins = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
names = ["jobs 1", "jobs 2", "jobs 2, no fusion metrics", "jobs 2, decode + encode only"]
def runs(b, name):
    return [json.load(open(os.path.join(work, f"{b}-{name}-{r}.json"))) for r in range(1, rounds + 1)]
for b in bins:
    print(f"\n{b}" + (" (medians)" if rounds > 1 else ""))
    print()
    print("| run | pairs | wall s | pairs/s | decode / fuse / encode (worker time) | peak MiB |")
    print("|---|---:|---:|---:|---|---:|")
    wall = {}
    for name in names:
        s = runs(b, name)
        med = lambda k: st.median(x[k] for x in s)
        wall[name] = med("wall_s")
        busy = med("decode_ms") + med("compute_ms") + med("encode_ms")
        share = lambda k: 100 * med(k) / busy if busy else 0
        print(f"| {name} | {s[0]['processed']} | {wall[name]:.2f} | {s[0]['processed'] / wall[name]:.2f} | "
              f"{share('decode_ms'):.0f}% / {share('compute_ms'):.0f}% / {share('encode_ms'):.0f}% | "
              f"{med('peak_rss_kb') / 1024:.0f} |")
    io = wall["jobs 2, decode + encode only"]
    stages = [json.load(open(os.path.join(work, f"{b}-stages-{r}.json"))) for r in range(1, rounds + 1)]
    print("\nper pair (jobs 1, ms; medians over the pairs" + (", then over the rounds" if rounds > 1 else "")
          + "): " + ", ".join(f"{k} {st.median(x[k] for x in stages):.1f}" for k in stages[0]))
    print()
    print(f"fusion adds {100 * (wall['jobs 2'] / io - 1):.0f}% to the decode + encode time "
          f"({100 * (wall['jobs 2, no fusion metrics'] / io - 1):.0f}% without the fusion metrics; "
          "jobs 2, wall clock)")
PY
