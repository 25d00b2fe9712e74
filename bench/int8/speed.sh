#!/usr/bin/env bash
# The README's AVX2 speed rows: one `vsvio bench --json` per preset and engine, back to back.
# Usage: bench/int8/speed.sh CALIBRATION [FRAMES] [THREADS]   (CALIBRATION: ROOT[:SEQS] for int8)
set -euo pipefail
calibration=$1
frames=${2:-300}
threads=${3:-2}
out=$(dirname "$0")/speed
mkdir -p "$out"
for preset in tiny paper; do
  for words in "reference fp32" "fast fp32" "onnx fp32" "onnx int8"; do
    set -- $words
    extra=()
    [ "$2" = int8 ] && extra=(--calibration "$calibration")
    python -m vsvio bench --preset "$preset" --usage 0.2 --frames "$frames" --threads "$threads" --engine "$1" \
      --dtype "$2" "${extra[@]}" --json > "$out/$preset-$1-$2.json"
  done
done
