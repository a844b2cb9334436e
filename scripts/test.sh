#!/usr/bin/env bash
# Every test of the project: the Rust core (std and no_std builds) and the Python suite
# on the installed package. Long soaks and sweeps are marked slow: scripts/test.sh --slow.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "== cargo test -p pms-core"
cargo test -p pms-core --release
echo "== no_std build of pms-core"
cargo build -p pms-core --no-default-features
echo "== pytest"
if [ "${1:-}" = "--slow" ]; then
    python -m pytest -m slow
else
    python -m pytest
fi
