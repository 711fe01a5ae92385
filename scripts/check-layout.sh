#!/usr/bin/env bash
# The layout rules (README.md, "Layout": loose modules, file sizes, no import cycle between the
# library's top-level modules), checked by tests/layout.rs.
set -euo pipefail
cd "$(dirname "$0")/.."
exec cargo test --test suite layout:: "$@"
