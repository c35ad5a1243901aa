#!/usr/bin/env bash
# Trade-off data for docs/tradeoff.svg: the demo design job at several
# performance bandwidths Ω₁ (rad/s), one real `waterbed design` run each.
# Prints {"tradeoff": [{"omega_1", "ms", "stein", "floor"}, ...]}; a design
# that fails (infeasible Ω₁) gets "ms": null.
set -euo pipefail
cd "$(dirname "$0")/../.."
WATERBED=${WATERBED:-"cargo run -q --"}
JOB=docs/jobs/demo_design.json
rows=()
for w in 0.5 1 1.5 2 2.5 3 3.5 4 4.5 5 5.5 6; do
  if out=$(jq --argjson w "$w" '.design.omega_1 = $w | .design.optimizer = {}' "$JOB" | $WATERBED design - 2>/dev/null); then
    rows+=("$(jq -c --argjson w "$w" '{omega_1: $w, ms: .ms, stein: .limit.stein_ms, floor: .limit.floor.ms_floor}' <<<"$out")")
  else
    rows+=("{\"omega_1\": $w, \"ms\": null}")
  fi
done
printf '{"tradeoff": [%s]}\n' "$(IFS=,; echo "${rows[*]}")"
