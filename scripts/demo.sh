#!/usr/bin/env bash
# The demo: simulate the embedded default input and run the pipeline stages on it.
set -euo pipefail
OUT=${1:-demo_out}
BIN=.venv/bin
mkdir -p "$OUT"
echo "== daaam sim (apartment preset) → $OUT/sim"
$BIN/daaam sim --out "$OUT/sim" --preset apartment --seed 1
echo "== daaam ingest → $OUT/run"
$BIN/daaam ingest "$OUT/sim/recording.mcap" --out "$OUT/run"
echo
echo "Outputs:"
echo "  recording:     $OUT/sim/recording.mcap (ground truth: $OUT/sim/ground_truth.json, questions: $OUT/sim/questions.json)"
echo "  frames:        $OUT/run/ingest/frames.parquet"
echo "  run ledger:    $OUT/run/run.json"
