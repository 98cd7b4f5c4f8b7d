#!/usr/bin/env bash
# The whole test suite: set-up, build, then every test through CTest. Fails when any test fails.
# Tests that need ../shared/data skip with a message when it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/build.sh
ctest --preset release "$@"
