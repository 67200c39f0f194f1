#!/usr/bin/env bash
# The demo: simulate the embedded default input (a small apartment recorded by a robot) and
# run the whole pipeline on it, then query the memory a little.
set -euo pipefail
OUT=${1:-demo_out}
BIN=.venv/bin
mkdir -p "$OUT"
echo "== daaam sim: rendering the default recording (apartment preset) → $OUT/sim"
$BIN/daaam sim --out "$OUT/sim" --preset apartment --seed 1
echo
echo "== daaam run: ingest → map → describe → optimize → cluster → export → $OUT/run"
$BIN/daaam run "$OUT/sim/recording.mcap" --out "$OUT/run"
echo
echo "== daaam export: a 3D picture, and files for the Rerun and Foxglove viewers"
$BIN/daaam export "$OUT/run" --format render,rrd,mcap
echo
echo "== daaam search: \"a red chair\""
$BIN/daaam search "$OUT/run" "a red chair" --top-k 5
echo
echo "== daaam eval memory: the memory against the simulator's ground truth"
$BIN/daaam eval memory "$OUT/run" --ground-truth "$OUT/sim/ground_truth.json"
echo
echo "Outputs:"
echo "  recording:      $OUT/sim/recording.mcap (ground truth $OUT/sim/ground_truth.json, questions $OUT/sim/questions.json)"
echo "  scene graph:    $OUT/run/export/scene_graph.json (+ .graphml, .sparkdsg.json)"
echo "  pictures:       $OUT/run/export/scene_graph.png (top view), scene_graph_3d.png (3D)"
echo "  3D viewers:     rerun $OUT/run/export/scene_graph.rrd; $OUT/run/export/scene_graph.mcap opens in Foxglove"
echo "  memory metrics: $OUT/run/eval/memory.json"
echo "  run ledger:     $OUT/run/run.json"
