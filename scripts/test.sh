#!/usr/bin/env bash
# Every test of the project: the Rust core (std and no_std builds, the firmware example) and the
# Python suite on the installed package, including the tests marked slow (the 10⁷-step soak and
# the full reproduction against its targets; together about a minute here).
#   bash scripts/test.sh          everything
#   bash scripts/test.sh --fast   skip the tests marked slow
#   bash scripts/test.sh --slow   only the tests marked slow
set -euo pipefail
cd "$(dirname "$0")/.."
mode="${1:-all}"
if [ "$mode" != "--slow" ]; then
    echo "== cargo test -p pms-core"
    cargo test -p pms-core --release
    echo "== no_std build of pms-core"
    cargo build -p pms-core --no-default-features
fi
echo "== pytest"
case "$mode" in
    --fast) python -m pytest ;;
    --slow) python -m pytest -m slow ;;
    *) python -m pytest -m "slow or not slow" ;;
esac
