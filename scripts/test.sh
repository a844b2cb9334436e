#!/usr/bin/env bash
# The project's tests: the Rust core (std and no_std builds) and the Python suite on the
# installed package. The long soaks and sweeps are marked slow and run separately.
#   bash scripts/test.sh          every test but the slow ones (what CI runs; ~15 min here)
#   bash scripts/test.sh --slow   only the slow ones: the 10⁷-step soak, the family sweeps of
#                                 identification, tracking and robust synthesis (~40 min)
#   bash scripts/test.sh --all    both
set -euo pipefail
cd "$(dirname "$0")/.."
mode="${1:-fast}"
if [ "$mode" != "--slow" ]; then
    echo "== cargo test -p pms-core"
    cargo test -p pms-core --release
    echo "== no_std build of pms-core"
    cargo build -p pms-core --no-default-features
fi
echo "== pytest"
# One BLAS thread: the suite's matrices are small, and threads fighting over them on a shared
# two-core machine made the aircraft µ fixture 6× slower (101 s vs 17 s).
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}" OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
case "$mode" in
    fast) python -m pytest ;;
    --slow) python -m pytest -m slow ;;
    --all) python -m pytest -m "slow or not slow" ;;
    *) echo "usage: bash scripts/test.sh [--slow | --all]" >&2; exit 2 ;;
esac
