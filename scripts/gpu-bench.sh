#!/usr/bin/env bash
# CPU reference vs GPU backend on the same generated frame pairs, as one markdown table.
#
#   scripts/gpu-bench.sh [OUT.md] [extra irfuse bench args...]
#
# Builds in release, runs `irfuse bench --backend cpu --backend gpu --size 640x512:1920x1080
# --pairs 8`, and prints the table (also written to OUT.md, default out/gpu-bench.md). The table
# has the engine's stage medians and, where the adapter has timestamp queries, the GPU device
# time of each stage (gpu_* rows). IRFUSE_ADAPTER=substring picks the adapter.
#
# When the GPU backend ran, it then runs the batch benchmark on it (scripts/batch-bench.sh:
# a generated flight through `irfuse batch --backend gpu`, --jobs 1 vs --jobs 2, where concurrent
# pairs overlap on the device) and appends that table too. BATCH_CAPTURES (default 60) and
# BATCH_SIZES (default 640x512:1920x1080) size the flight; BATCH_CAPTURES=0 skips it.
#
# On a machine whose Vulkan loader is missing (a bare GPU node), bring it first; DESIGN.md and
# the device notes describe unpacking libvulkan1 and pointing VK_DRIVER_FILES at the vendor ICD.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/gpu-bench.md}
[ $# -gt 0 ] && shift
mkdir -p "$(dirname "$out")"
json=$(mktemp)
log=$(mktemp)
trap 'rm -f "$json" "$log"' EXIT

cargo build --release --bin irfuse >&2
./target/release/irfuse bench --backend cpu --backend gpu --size 640x512:1920x1080 --pairs 8 \
  --json "$json" "$@" >"$log"
cat "$log" >&2

# serde_json's pretty output puts one key per line; collect backend, adapter and median_ms.
awk '
  /"backend":/ { n++; b[n] = $2; gsub(/[",]/, "", b[n]) }
  /"adapter":/ { s = $0; sub(/^[^:]*: "/, "", s); sub(/",?$/, "", s); a[n] = s }
  /"median_ms": \{/ { inm = 1; next }
  inm && /\}/ { inm = 0; next }
  inm {
    k = $1; gsub(/[":]/, "", k); v = $2; gsub(/,/, "", v)
    if (!(k in seen)) { seen[k] = 1; keys[++nk] = k }
    m[n, k] = v
  }
  /"pairs_per_s":/ { v = $2; gsub(/,/, "", v); pps[n] = v }
  /"registered":/ { v = $2; gsub(/,/, "", v); reg[n] = v }
  /"pairs":/ { v = $2; gsub(/,/, "", v); pairs[n] = v }
  END {
    order = "detect describe match homography register warp_blend total"
    split(order, o, " ")
    printf "| stage (median ms) |"; for (i = 1; i <= n; i++) printf " %s |", b[i]; print ""
    printf "|---|"; for (i = 1; i <= n; i++) printf "---:|"; print ""
    for (j = 1; j in o; j++) { k = o[j]; if (!(k in seen)) continue; done[k] = 1
      printf "| %s |", k; for (i = 1; i <= n; i++) printf " %s |", ((i, k) in m) ? sprintf("%.2f", m[i, k]) : "–"; print "" }
    for (j = 1; j <= nk; j++) { k = keys[j]; if (k in done) continue
      printf "| %s |", k; for (i = 1; i <= n; i++) printf " %s |", ((i, k) in m) ? sprintf("%.2f", m[i, k]) : "–"; print "" }
    printf "| pairs/s |"; for (i = 1; i <= n; i++) printf " %.1f |", pps[i]; print ""
    printf "| registered |"; for (i = 1; i <= n; i++) printf " %s/%s |", reg[i], pairs[i]; print ""
    print ""
    for (i = 1; i <= n; i++) printf "- %s: %s\n", b[i], a[i]
  }' "$json" | tee "$out"

captures=${BATCH_CAPTURES:-60}
if [ "$captures" -gt 0 ] && grep -q '"backend": "gpu"' "$json"; then
  echo >>"$out"
  scripts/batch-bench.sh "$captures" "${BATCH_SIZES:-640x512:1920x1080}" gpu jpg | tee -a "$out"
fi
echo "wrote $out" >&2
