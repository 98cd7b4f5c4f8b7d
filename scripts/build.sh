#!/usr/bin/env bash
# Configures and builds the release preset (after installing the packages). Prints where lhvis is.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
cmake --preset release >/dev/null
cmake --build --preset release
