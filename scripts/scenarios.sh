#!/usr/bin/env bash
# `make scenarios`: every shipped scenario (scenes/*.toml, scenes/ci/*.toml) run headless against
# its own [expect], with the learned detector (models/uav_detector.onnx) at the paper's 0.9 gate
# whatever detector the scenario names. scenes/calibrate.toml is `tandem calibrate`'s, not a flight.
# Prints one line per scenario and exits non-zero when any misses its expectations. SCENARIOS (a
# space-separated list) runs others instead, TANDEM another binary.
set -uo pipefail
cd "$(dirname "$0")/.."
tandem=${TANDEM:-./target/release/tandem}
model="$PWD/models/uav_detector.onnx"
failed=()
for f in ${SCENARIOS:-scenes/*.toml scenes/ci/*.toml}; do
  [ "$f" = scenes/calibrate.toml ] && continue
  start=$(date +%s%N)
  if out=$("$tandem" score "$f" --set detector.kind=learned --set "detector.model=\"$model\"" --set detector.confidence_gate=0.9 2>&1); then
    verdict=pass
  else
    verdict=FAIL
    failed+=("$f")
  fi
  printf '%-36s %s  %5.1f s wall  %s\n' "$f" "$verdict" "$(awk -v a="$start" -v b="$(date +%s%N)" 'BEGIN { print (b - a) / 1e9 }')" \
    "$(printf '%s\n' "$out" | sed -n 's/^  expect: //p')"
  [ "$verdict" = FAIL ] && printf '%s\n' "$out" | grep -E "expect|error|^  " | tail -8 | sed 's/^/    /'
done
if ((${#failed[@]})); then
  echo "scenarios: ${#failed[@]} missed their [expect]: ${failed[*]}"
  exit 1
fi
echo "scenarios: all passed with the learned detector"
