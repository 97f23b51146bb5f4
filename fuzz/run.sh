#!/bin/sh
# Runs one fuzz target for SECONDS (default 600) at the lowest priority, one process.
# Usage: fuzz/run.sh TARGET FEATURE [SECONDS]
set -eu
cd "$(dirname "$0")"
target=$1
feature=$2
seconds=${3:-600}
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/grouprec-fuzz-target}"
mkdir -p "corpus/$target" "artifacts/$target"
exec nice -n 19 cargo +nightly fuzz run -s none --features "$feature" "$target" "corpus/$target" -- \
    -max_total_time="$seconds" -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 \
    -jobs=1 -workers=1 -artifact_prefix="artifacts/$target/" -print_final_stats=1
