#!/usr/bin/env bash
# The project's whole test run, for a fresh machine and for CI (.ci/run calls it).
# It installs what it needs, then runs every stage in order and stops at the first failure.
# Each stage is a function in scripts/stages/<name>.sh; `scripts/test.sh <name>...` runs a subset.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TERM_COLOR=never
export PROPTEST_CASES="${PROPTEST_CASES:-256}"

stages=(setup fmt structure clippy test nostd)
# Stages added by later issues are listed here, in the order they run.
for extra in fuzz canbus python browser system foreign; do
  [ -f "scripts/stages/$extra.sh" ] && stages+=("$extra")
done
[ "$#" -gt 0 ] && stages=("$@")

for s in "${stages[@]}"; do
  # shellcheck source=/dev/null
  source "scripts/stages/$s.sh"
  echo "=== stage $s: start $(date -u +%H:%M:%S)"
  t0=$SECONDS
  "stage_$s"
  echo "=== stage $s: ok in $((SECONDS - t0)) s"
done
echo "=== all stages passed: ${stages[*]}"
