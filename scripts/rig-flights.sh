#!/usr/bin/env bash
# The rig-pass measurement of docs/BATCH.md ("Measured"): writes the 20-frame TNO flights of one
# rig (examples/rig_flights.rs), runs `irfuse batch --rig-consensus` on each and scores them
# (scripts/rig-flights-score.py: within 3 thermal px, wrong frames done, models, and the pairs'
# own claims).
# Usage: scripts/rig-flights.sh first|second OUT [NAME=IR:VI:L|D ...]
# Without names: the nine verified TNO scenes in L and D and four wrong-scene flights (the
# second rig's held-out set). BASELINE=path/to/irfuse also runs that binary (alternated per
# flight, into OUT/NAME/base) for a before/after comparison on the same load. MORE=DIR passes
# `--more DIR` to examples/rig_flights.rs (names `more/NAME`: the further held-out TNO scenes of
# scripts/tno-more-pairs.py). EXTRA="--flag value ..." adds options to this tree's `irfuse batch`
# (not the baseline's), to measure an option before it is a default.
set -euo pipefail
cd "$(dirname "$0")/.."
rig=${1:?first or second}
out=${2:?output folder}
shift 2
if [ $# -gt 0 ]; then
  specs=("$@")
else
  specs=()
  for s in 03 07 10 12 14 16 17 18 21; do specs+=("${s}L=$s:$s:L" "${s}D=$s:$s:D"); done
  specs+=(W16_12L=16:12:L W18_16D=18:16:D W03_17L=03:17:L W21_14D=21:14:D)
fi
case $rig in first) hint=1.8 ;; second) hint=2.0 ;; *) echo "rig: first or second" >&2; exit 2 ;; esac
cargo build --release --quiet --bin irfuse --example rig_flights
more=()
if [ -n "${MORE:-}" ]; then more=(--more "$MORE"); fi
target/release/examples/rig_flights "$out" --rig "$rig" "${more[@]}" "${specs[@]}" >/dev/null
names=()
for s in "${specs[@]}"; do names+=("${s%%=*}"); done
extra=()
if [ -n "${EXTRA:-}" ]; then read -r -a extra <<<"$EXTRA"; fi
run() { # BIN NAME OUTNAME [OPTION ...]
  local d=$out/$2
  rm -rf "${d:?}/$3"
  "$1" batch --thermal "$d/thermal" --rgb "$d/rgb" --thermal-times "$d/thermal.csv" \
    --rgb-times "$d/rgb.csv" --out "$d/$3" --backend cpu --offset-ms 0 --jobs 2 \
    --thumb-width 0 --scale-hint "$hint" --max-hint-move 0.15 --rig-consensus \
    --json "$d/$3.json" "${@:4}" >"$d/$3.log" 2>&1 || true
}
for n in "${names[@]}"; do
  if [ -n "${BASELINE:-}" ]; then run "$BASELINE" "$n" base; fi
  run target/release/irfuse "$n" run "${extra[@]}"
done
if [ -n "${BASELINE:-}" ]; then
  echo "== baseline ($BASELINE)"
  python3 scripts/rig-flights-score.py "$out" base "${names[@]}"
  echo "== this tree"
fi
python3 scripts/rig-flights-score.py "$out" run "${names[@]}"
