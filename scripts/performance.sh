#!/usr/bin/env bash
# Regenerates the figures of docs/PERFORMANCE.md on this machine: each area's commands, their raw
# output under OUT (default runs/performance), and the tables as docs/PERFORMANCE.md prints them
# on stdout (scripts/performance_tables.py). About 30 minutes on two cores. Every run that
# measures speed starts on an empty Mesa shader cache and, where it is a loop's, on a seed never
# run before.
#   scripts/performance.sh [OUT]                         every area
#   AREAS="physics tracker" scripts/performance.sh       some of them
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-runs/performance}
tandem=${TANDEM:-./target/release/tandem}
mkdir -p "$out" "$out/scenes"
cold() { MESA_SHADER_CACHE_DIR=$(mktemp -d) "$@"; }
want() { [ -z "${AREAS:-}" ] || [[ " $AREAS " == *" $1 "* ]]; }
timed() { /usr/bin/env time -f "%e %M" -o "$1" "${@:2}"; }

{
  echo "cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
  echo "cores=$(nproc)"
  echo "memory_gib=$(free -g | awk '/Mem:/ {print $2}')"
  echo "date=$(date -u +%F)"
  echo "commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
} > "$out/machine.txt"

if want physics; then
  "$tandem" bench physics > "$out/physics.json"
fi
if want sensors; then
  cold "$tandem" bench sensors > "$out/sensors.json"
fi
if want scenarios; then
  for f in scenes/*.toml; do
    [ "$f" = scenes/calibrate.toml ] && continue
    cold "$tandem" run "$f" --out "$out/run/$(basename "$f" .toml)" > /dev/null 2>&1 || true
  done
fi
if want loop; then
  for scenario in scenes/outdoor_follow.toml scenes/ci/outdoor_follow.toml scenes/indoor_tracking.toml; do
    cold "$tandem" bench loop --scenario "$scenario" > "$out/loop-$(echo "$scenario" | tr / _).json"
  done
fi
if want tracker; then
  for scenario in scenes/indoor_tracking.toml scenes/outdoor_follow.toml; do
    "$tandem" bench tracker --scenario "$scenario" --repeats 10 > "$out/tracker-$(basename "$scenario" .toml).json"
  done
fi
if want accuracy; then
  for f in scenes/indoor_tracking.toml scenes/indoor_replay.toml scenes/outdoor_follow.toml scenes/ci/*.toml; do
    m=$(echo "$f" | sed 's#scenes/##; s#\.toml##; s#/#_#g')
    "$tandem" score --no-expect "$f" > "$out/score-$m.json"
    "$tandem" score --no-expect "$f" --config scenes/overlays/paper_tracker.toml > "$out/score-$m-paper.json"
    "$tandem" score --no-expect "$f" --config scenes/overlays/latency_aware.toml > "$out/score-$m-late.json"
  done
fi
if want stress; then
  cold "$tandem" stress --flights 40 --detector learned > "$out/stress.json" 2> "$out/stress.log"
  "$tandem" stress --flights 40 --detector learned --config scenes/overlays/paper_tracker.toml \
    > "$out/stress-paper.json" 2> "$out/stress-paper.log"
fi
if want detector; then
  "$tandem" dataset --replace --out "$out/heldout" --n 2000 --seed 101 --no-restyle --scene scenes/indoor_vicon.xml \
    --scene scenes/outdoor_field.xml --scene scenes/warehouse.xml --scene scenes/courtyard.xml > /dev/null 2>&1
  "$tandem" eval-detector --data "$out/heldout" --split all --threads 1 > "$out/detector.json"
fi
if want scenes; then
  # Procedural scenes no training used (seeds from 100 on), dusk and noon, indoors and outdoors,
  # and the held-out courtyard, each rendered as a scenario does (no restyling).
  for spec in indoor:101 indoor:107 outdoor:108 outdoor:114; do
    kind=${spec%%:*}; seed=${spec#*:}
    "$tandem" scene --kind "$kind" --seed "$seed" --out "$out/scenes/${kind}_$seed.xml" > "$out/scenes/${kind}_$seed.txt"
    "$tandem" dataset --replace --out "$out/heldout-${kind}_$seed" --scene "$out/scenes/${kind}_$seed.xml" --no-restyle --n 300 --seed 7 > /dev/null 2>&1
  done
  "$tandem" dataset --replace --out "$out/heldout-courtyard" --scene scenes/courtyard.xml --no-restyle --n 300 --seed 7 > /dev/null 2>&1
  for model in uav_detector uav_detector_scenes; do
    for d in "$out"/heldout-*_* "$out/heldout-courtyard"; do
      "$tandem" eval-detector --data "$d" --model "models/$model.onnx" --split all --threads 1 --sizes 416 \
        > "$out/scene-$model-$(basename "$d").json"
    done
  done
fi
if want bags; then
  timed "$out/bag-run.time" "$tandem" run scenes/outdoor_follow.toml --out "$out/bag-run" --mcap "$out/follow.mcap" > /dev/null
  timed "$out/bag-track.time" "$tandem" track "$out/follow.mcap" --out "$out/bag-track" > /dev/null
  du -b "$out/follow.mcap" | cut -f1 > "$out/bag.bytes"
fi
if want calibration; then
  timed "$out/calibrate.time" "$tandem" calibrate scenes/calibrate.toml --out "$out/extrinsic.toml" > "$out/calibrate.json"
fi
if want budget; then
  "$tandem" budget scenes/indoor_tracking.toml --out "$out/budget.json" > /dev/null
fi
python3 scripts/performance_tables.py "$out"
