#!/usr/bin/env bash
# Runs every test: formatting and lints (rustfmt, clippy), Rust (unit, property, integration) and the Python/Node verification of written assets.
# Set-up is part of it: the pinned venv (bpy, usd-core) and gltf-validator are created on first use
# (scripts/env.sh) and reused afterwards. Usage: scripts/test.sh
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh

out="${SPINERIG_TEST_OUT:-target/verify}"
rm -rf "$out" && mkdir -p "$out"
# Tests that write sample assets (tests/integration/gltf.rs: validator_samples) put them here too.
export SPINERIG_TEST_OUT="$(cd "$out" && pwd)"

echo "== rigs/*.json, rigs/README.md and the ANSUR II extract regenerate (scripts/make_rigs.py --check)"
# From the survey's files where they are (../shared/data/ansur2, or SPINERIG_ANSUR=DIR), which also checks the
# checked-in extract rigs/ansur/ansur2_torso.csv.gz; elsewhere (a clone on its own) from that extract.
python3 scripts/make_rigs.py --check ${SPINERIG_ANSUR:+--ansur "$SPINERIG_ANSUR"}
echo "== cargo fmt --check, cargo clippy -D warnings"
cargo fmt --check
cargo clippy --release --quiet --all-targets -- -D warnings

echo "== cargo test"
cargo test --release --quiet
bin=target/release/spinerig
cargo build --release --quiet

echo "== Python module: maturin wheel (python/), pytest against the CLI (log in target/python-build.log)"
# The wheel is installed into this checkout's target/python (not into the shared venv, which concurrent
# checkouts use at the same time); pytest runs with the venv's interpreter and that folder on PYTHONPATH.
rm -f target/wheels/spinerig-*.whl
"$SPINERIG_MATURIN" build --release -m python/Cargo.toml --out target/wheels >target/python-build.log 2>&1 \
  || { tail -30 target/python-build.log; exit 1; }
wheel=(target/wheels/spinerig-*-abi3-*.whl)
rm -rf target/python
"$SPINERIG_PYTHON" -m pip install --quiet --disable-pip-version-check --no-deps --target target/python "${wheel[0]}"
export SPINERIG_WHEEL="$PWD/${wheel[0]}"
SPINERIG_BIN="$PWD/$bin" PYTHONPATH="$PWD/target/python" "$SPINERIG_PYTHON" -m pytest -q -p no:cacheprovider python/tests

echo "== Blender extension: build the zip, install it headless, import, bend live (scripts/check_addon.py; log in target/check_addon.log)"
scripts/build_extension.sh target/spinerig-blender.zip
# A fresh, private Blender user folder: the extension installs there, never into ~/.config/blender.
blender_user="$(mktemp -d)"
if BLENDER_USER_RESOURCES="$blender_user" SPINERIG_BIN="$PWD/$bin" "$SPINERIG_PYTHON" scripts/check_addon.py \
    target/spinerig-blender.zip target/addon --render target/addon/panel.png >target/check_addon.log 2>&1; then
  grep -E '^FAIL' target/check_addon.log || true
  tail -1 target/check_addon.log
else
  grep -E '^FAIL|Error' target/check_addon.log || tail -20 target/check_addon.log
  tail -1 target/check_addon.log
  rm -rf "$blender_user"
  exit 1
fi
rm -rf "$blender_user"

echo "== writing assets into $out"
# (assets are added here by each area: pose, bake, usd)
# pose: every rig x both skin modes in the rest pose, the paper's Figure 1 target, and a .gltf (+ .bin).
for rig in adult-average male-95 female-5; do
  for skin in smooth slices; do
    "$bin" pose --rig "$rig" --skin "$skin" -o "$out/pose_${rig}_${skin}_rest.glb"
  done
  "$bin" pose --rig "$rig" --target -52,58,-7 -o "$out/pose_${rig}_smooth_fig1.glb"
done
"$bin" pose --rig male-95 --skin slices --target -52,58,-7 -o "$out/pose_male-95_slices_fig1.gltf"
# The torso-only body (--body torso) in both skins, posed and baked, beside the default whole figure.
for skin in smooth slices; do
  "$bin" pose --rig male-95 --body torso --skin "$skin" --target -52,58,-7 -o "$out/pose_torso_${skin}_fig1.glb" -o "$out/pose_torso_${skin}_fig1.usda"
  "$bin" bake roll --rig female-5 --body torso --skin "$skin" --quiet -o "$out/bake_torso_${skin}_roll.glb" -o "$out/bake_torso_${skin}_roll.usda"
done
# bake: every rig x every built-in clip, and the three clips as three animations of one file.
for rig in adult-average male-95 female-5; do
  for clip in breathing roll circle; do
    "$bin" bake "$clip" --rig "$rig" --quiet -o "$out/bake_${rig}_${clip}.glb"
  done
done
"$bin" bake breathing roll circle --quiet -o "$out/clips.glb"
"$bin" bake roll --skin slices --fps 24 --quiet -o "$out/bake_roll_slices.gltf"
# usd: a .usda beside pose/bake assets, with the same stem, so that Blender's USD export of the .glb
# (check_blender.py --usd-out) pairs with spinerig's own .usda (check_usd.py --pair).
for rig in adult-average male-95 female-5; do
  "$bin" pose --rig "$rig" -o "$out/pose_${rig}_smooth_rest.usda"
  "$bin" pose --rig "$rig" --target -52,58,-7 -o "$out/pose_${rig}_smooth_fig1.usda"
  for clip in breathing roll circle; do
    "$bin" bake "$clip" --rig "$rig" --quiet -o "$out/bake_${rig}_${clip}.usda"
  done
done
"$bin" pose --rig male-95 --skin slices --target -52,58,-7 -o "$out/pose_male-95_slices_fig1.usda"
# Figure 5, where a relax shape weighs 1 (the validator, Blender and usd-core see it at work).
"$bin" pose --rig male-95 --target 18,108,-68 -o "$out/pose_male-95_smooth_fig5.glb" -o "$out/pose_male-95_smooth_fig5.usda" 2>/dev/null
"$bin" bake breathing roll circle --quiet -o "$out/clips.usda"
"$bin" bake roll --skin slices --fps 24 --quiet -o "$out/bake_roll_slices.usda"
# A rig with another joint count (25, cervical joints included): glTF and USD of one pose and two clips.
"$bin" pose --rig rigs/cervical-25.json --target -52,58,-7 -o "$out/pose_cervical-25_fig1.glb" -o "$out/pose_cervical-25_fig1.usda"
"$bin" bake breathing circle --rig rigs/cervical-25.json --quiet \
  -o "$out/bake_cervical-25_breathing_circle.glb" -o "$out/bake_cervical-25_breathing_circle.usda"
# --onto: clips and a pose written into an existing character that carries the vertebral chain (here
# spinerig's own female-5 asset, read back as a user file), checked below like every other glTF.
"$bin" bake breathing roll circle --rig female-5 --onto "$out/pose_female-5_smooth_rest.glb" --quiet -o "$out/onto_female-5_clips.glb"
"$bin" pose --rig female-5 --target -52,58,-7 --onto "$out/pose_female-5_smooth_rest.glb" -o "$out/onto_female-5_fig1.glb" >/dev/null
# A batch body blended between two anchor statures (manifest `anchor_spacing`), checked like the others.
echo '{"rigs": ["male-95"], "statures": [1.7737], "clips": ["roll"], "formats": ["glb", "usda"], "anchor_spacing": 0.02}' > "$out/anchored.json"
"$bin" batch "$out/anchored.json" -o "$out/anchored" --quiet
for f in "$out"/anchored/*; do mv "$f" "$out/batch_anchored_$(basename "$f")"; done
rmdir "$out/anchored"

# Characters nobody here wrote: the CC0 MakeHuman base mesh with its own mixamo and game_engine rigs and
# weights, exported by Blender's glTF exporter, and the mixamo one as a VRM 1.0 model (its bones found through
# the VRMC_vrm humanoid map; scripts/make_characters.py; the data is fetched on first use).
echo "== test characters (MakeHuman CC0, scripts/make_characters.py)"
chars="$out/characters"
"$SPINERIG_PYTHON" scripts/make_characters.py "$chars" 2>&1 | grep -E '^wrote|Error|error' || { echo "== FAILED: make_characters.py"; exit 1; }
node scripts/validate_gltf.mjs "$chars"/*.glb "$chars"/*.vrm
echo "== rigs/body/ regenerates from the same wheel (scripts/extract_makehuman.py --check)"
"$SPINERIG_PYTHON" scripts/extract_makehuman.py --check
echo "== test characters bound and played: no new folds or intersections, volume ±2 % (cargo test -- --ignored test_characters)"
SPINERIG_CHARACTERS="$chars" cargo test --release --quiet --test integration -- --ignored test_characters
# bind: the vertebral chain put into each test character (and into the VRM-named preset skeleton), then
# the clips played --onto it; validated here, checked in Blender against the original below.
bound="$out/bound"
mkdir -p "$bound"
"$bin" bake breathing --skeleton vrm --quiet -o "$bound/vrm_skeleton.glb"
bind_checks=()
for c in "$chars/makehuman_mixamo.glb" "$chars/makehuman_game_engine.glb" "$chars/makehuman_vrm.vrm" "$bound/vrm_skeleton.glb"; do
  stem="$(basename "$c")"; stem="${stem%.*}"
  "$bin" bind "$c" --quiet -o "$bound/${stem}_bound.glb"
  "$bin" bake breathing roll circle --onto "$bound/${stem}_bound.glb" --quiet -o "$bound/${stem}_played.glb" -o "$bound/${stem}_played.usda"
  bind_checks+=("$c" "$bound/${stem}_bound.glb" "$bound/${stem}_played.glb")
done
echo "== bound characters: glTF-Validator"
node scripts/validate_gltf.mjs "$bound"/*_bound.glb "$bound"/*_played.glb

shopt -s nullglob
gltfs=("$out"/*.glb "$out"/*.gltf)
if [ ${#gltfs[@]} -gt 0 ]; then
  echo "== glTF-Validator"
  node scripts/validate_gltf.mjs "${gltfs[@]}"
fi

usdas=("$out"/*.usda "$bound"/*_played.usda)
py_start=$SECONDS
py_failed=0
# Runs one Python checker with its output in a log: prints the FAIL lines and the closing count.
run_check() {
  local log="$1"; shift
  if "$SPINERIG_PYTHON" "$@" >"$log" 2>&1; then
    tail -1 "$log"
  else
    grep -E '^FAIL' "$log" || tail -20 "$log"
    tail -1 "$log"
    py_failed=1
  fi
}
echo "== Blender $("$SPINERIG_PYTHON" -c 'import bpy; print(bpy.app.version_string)' 2>/dev/null): import ${#gltfs[@]} glTF + ${#usdas[@]} .usda, export USD (scripts/check_blender.py; log in $out/check_blender.log)"
mkdir -p "$out/blender"
run_check "$out/check_blender.log" scripts/check_blender.py --usd-out "$out/blender" "${gltfs[@]}" "${usdas[@]}"

# Round trips: Blender's USD export of X.glb / X.gltf (blender/X.from-glb.usda, .from-gltf.usda) against
# spinerig's own X.usda, when both exist.
pairs=()
for b in "$out"/blender/*.usda; do
  stem="$(basename "$b")"; stem="${stem%.from-*.usda}"
  s="$out/$stem.usda"
  if [ -f "$s" ]; then pairs+=(--pair "$b" "$s"); fi
done
echo "== usd-core: ${#usdas[@]} spinerig stages, $(( ${#pairs[@]} / 3 )) Blender round trips (scripts/check_usd.py; log in $out/check_usd.log)"
run_check "$out/check_usd.log" scripts/check_usd.py "${usdas[@]}" "${pairs[@]}"
# Retargeting: the built-in clips on the preset skeletons and on the test characters' own skeletons
# (bake --skeleton), validated, then played in Blender against spinerig's per-key reference.
rt="$out/retarget"
mkdir -p "$rt"
rt_checks=()
for s in mixamo ue5 vrm unity "$chars/makehuman_mixamo.glb" "$chars/makehuman_game_engine.glb" "$chars/makehuman_vrm.vrm"; do
  stem="$(basename "$s")"; stem="${stem%.*}"
  "$bin" bake breathing roll circle --skeleton "$s" --quiet -o "$rt/$stem.glb" --report "$rt/$stem.json"
  # MakeHuman's game_engine skeleton has one rigid bone (spine_03) over the whole thorax: its end cannot
  # follow the vertebral chain closer than the chord's shortening in the roll's deep flexion (~35 mm).
  case "$stem" in makehuman_game_engine) rt_checks+=(--max-end-mm 40) ;; *) rt_checks+=(--max-end-mm 15) ;; esac
  rt_checks+=("$rt/$stem.json" "$rt/$stem.glb")
done
echo "== retargeted clips: glTF-Validator and Blender (scripts/check_retarget.py; log in $out/check_retarget.log)"
node scripts/validate_gltf.mjs "$rt"/*.glb
run_check "$out/check_retarget.log" scripts/check_retarget.py "${rt_checks[@]}"
echo "== bound characters in Blender: one armature, weights kept, sums at every key, volume and folds (scripts/check_bind.py; log in $out/check_bind.log)"
run_check "$out/check_bind.log" scripts/check_bind.py "${bind_checks[@]}"
# Names with control characters, quotes and backslashes (tests/names/): usd-core reads them back exactly,
# the stage passes every check_usd.py check, the .gltf passes the validator.
mkdir -p "$out/names"
"$bin" bake tests/names/clip_hostile_name.json --rig tests/names/rig_hostile_name.json --quiet \
  -o "$out/names/hostile.usda" -o "$out/names/hostile.gltf"
echo "== hostile names: usd-core and glTF-Validator read them back (scripts/check_names.py; log in $out/check_names.log)"
run_check "$out/check_names.log" scripts/check_names.py tests/names/clip_hostile_name.json tests/names/rig_hostile_name.json \
  "$out/names/hostile.usda" "$out/names/hostile.gltf"
run_check "$out/check_names_usd.log" scripts/check_usd.py "$out/names/hostile.usda"
node scripts/validate_gltf.mjs "$out/names/hostile.gltf" | tail -1
echo "== Python verification took $(( SECONDS - py_start )) s"
if [ "$py_failed" -ne 0 ]; then
  echo "== FAILED: see the FAIL lines above and the logs in $out"
  exit 1
fi
echo "== all tests passed"
