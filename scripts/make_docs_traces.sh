#!/usr/bin/env bash
# Regenerates the trace pictures in docs/ (README: `spinerig trace`) with the release binary.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin=target/release/spinerig
for clip in roll circle; do
  "$bin" trace "$clip" --site head --site C7_T1 --site T6_T7 --site T12_L1 -o "docs/$clip.svg"
done
"$bin" trace breathing --site head -o docs/breathing.svg
