#!/usr/bin/env bash
# Batch throughput on a generated flight: pairs/s with --jobs 1 and --jobs 2, the share of time
# in decode / fuse / encode, and what fusion adds to a decode + encode-only run of the same flight.
# Usage: scripts/batch-bench.sh [CAPTURES=60] [SIZES=640x512:1920x1080] [BACKEND=cpu] [FORMAT=jpg]
set -euo pipefail
cd "$(dirname "$0")/.."
captures=${1:-60}
sizes=${2:-640x512:1920x1080}
backend=${3:-cpu}
format=${4:-jpg}
cargo build --release --quiet --bin irfuse --example synth_flight
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
target/release/examples/synth_flight "$work/flight" "$captures" "$sizes" >/dev/null
f="$work/flight"
common=(--thermal "$f/thermal" --rgb "$f/rgb" --thermal-times "$f/thermal.csv" --rgb-times "$f/rgb.csv"
        --backend "$backend" --format "$format" --no-html --thumb-width 0 --force)
run() { # name, extra args...
  local name=$1; shift
  target/release/irfuse batch "${common[@]}" --out "$work/$name" --json "$work/$name.json" "$@" >/dev/null 2>&1 || true
  python3 - "$work/$name.json" "$name" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
busy = s["decode_ms"] + s["compute_ms"] + s["encode_ms"]
share = lambda k: 100 * s[k] / busy if busy else 0
print(f"| {sys.argv[2]} | {s['processed']} | {s['wall_s']:.2f} | {s['processed'] / s['wall_s']:.2f} | "
      f"{share('decode_ms'):.0f}% / {share('compute_ms'):.0f}% / {share('encode_ms'):.0f}% | {s['peak_rss_kb'] / 1024:.0f} |")
PY
}
echo "flight: $captures captures, $sizes, backend $backend, composites .$format, $(nproc) cores"
echo
echo "| run | pairs | wall s | pairs/s | decode / fuse / encode (worker time) | peak MiB |"
echo "|---|---:|---:|---:|---|---:|"
run "jobs 1" --jobs 1
run "jobs 2" --jobs 2
run "jobs 2, no fusion metrics" --jobs 2 --no-metrics
run "jobs 2, decode + encode only" --jobs 2 --io-only
python3 - "$work" <<'PY'
import json, sys, os
w = sys.argv[1]
full = json.load(open(os.path.join(w, "jobs 2.json")))
io = json.load(open(os.path.join(w, "jobs 2, decode + encode only.json")))
print()
nm = json.load(open(os.path.join(w, "jobs 2, no fusion metrics.json")))
print(f"fusion adds {100 * (full['wall_s'] / io['wall_s'] - 1):.0f}% to the decode + encode time "
      f"({100 * (nm['wall_s'] / io['wall_s'] - 1):.0f}% without the fusion metrics; jobs 2, wall clock)")
PY
