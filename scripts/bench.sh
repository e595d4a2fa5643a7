#!/usr/bin/env bash
# Reproduces BENCHMARKS.md: criterion benches, the Blender baseline, peak memory of a 1-hour bake and the
# 1000-asset batch, all in one run on this machine. Usage: scripts/bench.sh [--quick]
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
quick=${1:-}
cargo build --release --quiet
bin=target/release/spinerig
out=target/bench && rm -rf "$out" && mkdir -p "$out"

echo "== criterion (cargo bench --bench spinerig)"
if [ "$quick" = "--quick" ]; then crit="--warm-up-time 1 --measurement-time 3"; else crit=""; fi
cargo bench --quiet --bench spinerig -- $crit 2>&1 | grep -E "^[a-z_]+/|time:|thrpt:"

echo "== Blender baseline (scripts/bench_blender.py): same breathing clip keyed through bpy + Blender's glTF export"
for spec in "5 30" "10 60" "60 60"; do
  set -- $spec
  "$SPINERIG_PYTHON" scripts/bench_blender.py "$bin" "$out/blender" --seconds "$1" --fps "$2" 2>/dev/null | tail -1
done

echo "== peak memory of a 1-hour 60 fps bake (/usr/bin/time -v)"
/usr/bin/time -v "$bin" bake breathing --fps 60 --duration 3600 --quiet -o "$out/hour.glb" 2> "$out/time.txt" >/dev/null
rss_kb=$(grep "Maximum resident" "$out/time.txt" | awk '{print $NF}')
size=$(stat -c %s "$out/hour.glb")
echo "output $size bytes, peak RSS $((rss_kb * 1024)) bytes, ratio $(python3 -c "print(round($rss_kb*1024/$size, 2))")"

echo "== batch: 1000 breathing assets from a manifest of statures (every body built; then anchors every 2 cm)"
echo '{"rigs": ["adult-average"], "statures": {"from": 1.45, "to": 1.95, "count": 1000}, "clips": ["breathing"], "formats": ["glb"]}' > "$out/manifest.json"
/usr/bin/time -f "every body built: %e s wall, %U s user, %S s system" "$bin" batch "$out/manifest.json" -o "$out/batch" --quiet
echo '{"rigs": ["adult-average"], "statures": {"from": 1.45, "to": 1.95, "count": 1000}, "clips": ["breathing"], "formats": ["glb"], "anchor_spacing": 0.02}' > "$out/anchored.json"
/usr/bin/time -f "anchors every 2 cm: %e s wall, %U s user, %S s system" "$bin" batch "$out/anchored.json" -o "$out/anchored" --quiet
