#!/usr/bin/env bash
# The test command of the README: installs what the tests need when it is missing, then runs them.
set -euo pipefail
cd "$(dirname "$0")/.."

# What the tests need from Debian: software Vulkan (Mesa lavapipe) for the GPU-backend tests,
# FFmpeg for the video inputs and outputs of flights, Chromium to render the flight report,
# sqlite3 to query run databases, exiftool and GDAL (gdalinfo) to read back the metadata outputs
# keep.
need=()
ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 || need+=(mesa-vulkan-drivers libvulkan1)
command -v ffmpeg >/dev/null 2>&1 || need+=(ffmpeg)
command -v chromium >/dev/null 2>&1 || need+=(chromium)
command -v sqlite3 >/dev/null 2>&1 || need+=(sqlite3)
command -v exiftool >/dev/null 2>&1 || need+=(libimage-exiftool-perl)
command -v gdalinfo >/dev/null 2>&1 || need+=(gdal-bin)
if [ ${#need[@]} -gt 0 ]; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    echo "test.sh: installing ${need[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
  else
    echo "test.sh: missing ${need[*]}; install with: sudo apt-get install -y ${need[*]}" >&2
  fi
fi

# The sample data beside the checkout (../shared/data) is read by some tests.
if [ ! -d ../shared/data ]; then
  echo "test.sh: warning: ../shared/data not found; tests that read it will fail" >&2
fi

# The CPU-only build (without the default features gpu and batch) must keep compiling: a type
# check of the library and the command line, about a minute or two on a cold cache.
cargo check --no-default-features --lib --bins

log=$(mktemp)
trap 'rm -f "$log"' EXIT
set +e
cargo test --all-targets "$@" 2>&1 | tee "$log"
status=${PIPESTATUS[0]}
set -e
# One closing line over every test binary (cargo prints one per binary, the last often empty).
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i; if ($(i+1) ~ /^ignored/) s += $i } }
     END { printf "tests: %d passed, %d failed, %d skipped\n", p, f, s }' "$log"
exit "$status"
