#!/usr/bin/env bash
# The test command of the README: installs what the tests need when it is missing, then runs them.
set -euo pipefail
cd "$(dirname "$0")/.."

# Software Vulkan (Mesa lavapipe) for the GPU-backend tests.
if ! ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    echo "test.sh: installing Mesa lavapipe (mesa-vulkan-drivers, libvulkan1)"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mesa-vulkan-drivers libvulkan1 >/dev/null
  else
    echo "test.sh: lavapipe is missing; install it with: sudo apt-get install -y mesa-vulkan-drivers libvulkan1" >&2
  fi
fi

# The sample data beside the checkout (../shared/data) is read by some tests.
if [ ! -d ../shared/data ]; then
  echo "test.sh: warning: ../shared/data not found; tests that read it will fail" >&2
fi

cargo test --all-targets "$@"
