#!/usr/bin/env bash
# Run every fuzz target for SECONDS (default 60) each and print executions per target.
#   bash fuzz/run_all.sh [SECONDS]
# Needs cargo-fuzz (`cargo install cargo-fuzz`); RUSTC_BOOTSTRAP lets it use -Z flags on stable.
set -uo pipefail
cd "$(dirname "$0")"
secs=${1:-60}
export RUSTC_BOOTSTRAP=1
for t in preisach_step preisach_inverse sos_step statespace_step composite_step; do
    mkdir -p corpus/$t
    cargo fuzz run -O "$t" corpus/$t -- -max_total_time="$secs" -print_final_stats=1 \
        -max_len=4096 2>&1 | grep -E "stat::number_of_executed_units|stat::average_exec_per_sec|SUMMARY|panicked|ERROR" \
        | sed "s/^/$t: /"
done
