//! USD writer: a small asset against the committed golden file, the static-pose case, atomic writes.
//! Regenerate the golden file (after reviewing the diff) with `SPINERIG_UPDATE_GOLDEN=1 cargo test usd`.

use std::path::PathBuf;

use glam::{Quat, Vec3};
use spinerig::asset::{Animation, Asset};
use spinerig::corrective::Morph;
use spinerig::export::usd::{usda_text, write_usda, write_usda_file};
use spinerig::pose::{Skeleton, joint_rotation, sums};
use spinerig::rig::{Angles, Rig};
use spinerig::torso::TorsoMesh;

fn golden(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden").join(name)
}

/// The default rig cut down to its three lowest joints (L3_L4, L4_L5, L5_S1) and two vertebrae, with
/// every number the writer sees fixed here, so the golden files change only when the writer does
/// (not when the spine database is revised).
fn small_rig() -> Rig {
    let mut rig = Rig::default_rig();
    let n = rig.joints.len();
    rig.joints.drain(..n - 3);
    rig.vertebrae.drain(..n - 3);
    rig.name = "small".into();
    rig.anthropometry.sacrum_height = 1.0;
    rig.anthropometry.head_height = 0.2;
    for (j, (flexion, disk)) in rig.joints.iter_mut().zip([(-6.0, 0.011), (-8.0, 0.012), (-12.0, 0.013)]) {
        j.rest = Angles::new(flexion, 0.0, 0.0);
        j.limits.flexion = [-30.0, 30.0];
        j.limits.axial = [-10.0, 10.0];
        j.limits.lateral = [-10.0, 10.0];
        j.disk_height = disk;
        j.flexion_axis.height = 0.3;
        j.flexion_axis.depth = 0.25;
    }
    for (v, h) in rig.vertebrae.iter_mut().zip([0.027, 0.028]) {
        v.size = [0.05, h, 0.035];
    }
    rig.validate("small rig").expect("the cut-down rig is valid");
    rig
}

/// A box from the sacrum to L4: its bottom four corners bound to `sacrum`, its top four split between
/// L4_L5 and L3_L4.
fn box_mesh() -> TorsoMesh {
    let (lo, hi) = (Vec3::new(-0.1, 0.9, -0.05), Vec3::new(0.1, 1.1, 0.05));
    let positions: Vec<Vec3> =
        (0..8).map(|i| Vec3::new(if i & 1 == 0 { lo.x } else { hi.x }, if i & 2 == 0 { lo.y } else { hi.y }, if i & 4 == 0 { lo.z } else { hi.z })).collect();
    let centre = (lo + hi) / 2.0;
    let normals = positions.iter().map(|p| (*p - centre).normalize()).collect();
    #[rustfmt::skip]
    let indices = vec![0, 2, 1, 1, 2, 3, 4, 5, 6, 5, 7, 6, 0, 1, 4, 1, 5, 4, 2, 6, 3, 3, 6, 7, 0, 4, 2, 2, 4, 6, 1, 3, 5, 3, 7, 5];
    let joints = positions.iter().map(|p| if p.y < centre.y { [0, 0, 0, 0] } else { [2, 3, 0, 0] }).collect();
    let weights = positions.iter().map(|p| if p.y < centre.y { [1.0, 0.0, 0.0, 0.0] } else { [0.5, 0.5, 0.0, 0.0] }).collect();
    TorsoMesh { positions, normals, uvs: Vec::new(), indices, joints, weights }
}

/// A three-key clip at 10 keys per second: rest, a forward bend with a twist, rest again.
fn small_clip(rig: &Rig) -> Animation {
    let rest = rig.rest_pose();
    let bent: Vec<Angles> = rest.iter().map(|a| Angles::new(a.flexion + 10.0, a.axial - 4.0, a.lateral + 2.5)).collect();
    let keys = [rest.clone(), bent, rest];
    Animation {
        name: "nod and twist".into(),
        fps: 10,
        targets: keys.iter().map(|k| sums(k)).collect(),
        rotations: keys.iter().flat_map(|k| k.iter().map(|a| joint_rotation(*a).as_quat()).collect::<Vec<Quat>>()).collect(),
        joints: rig.joints.len(),
        breath: vec![],
    }
}

fn small_asset(animated: bool) -> Asset {
    let rig = small_rig();
    let skeleton = Skeleton::from_rig(&rig);
    let animations = if animated { vec![small_clip(&rig)] } else { vec![] };
    let pose = rig.rest_pose().iter().map(|a| Angles::new(a.flexion + 5.0, a.axial, a.lateral)).collect();
    Asset { torso: box_mesh(), skeleton, pose, animations, rig, morphs: vec![] }
}

/// Two hand-made sparse morphs per joint (rig order, `flex_J`, `ext_J`) on the box's top corners, fixed
/// here so the golden file does not follow `corrective::build`'s fit.
fn box_morphs(rig: &Rig) -> Vec<Morph> {
    let mut out = Vec::new();
    for (j, joint) in rig.joints.iter().enumerate() {
        for (side, s) in [("flex", 0.001 * (j + 1) as f32), ("ext", -0.0005 * (j + 1) as f32)] {
            let indices = if j == 0 { vec![2, 3, 6, 7] } else { vec![3, 7] };
            let offsets = indices.iter().map(|&i| Vec3::new(if i & 1 == 0 { -s } else { s }, 0.0, if i & 4 == 0 { -s } else { s })).collect();
            out.push(Morph { name: format!("{side}_{}", joint.name), indices, offsets });
        }
    }
    out
}

fn small_asset_with_morphs(animated: bool) -> Asset {
    let mut a = small_asset(animated);
    a.morphs = box_morphs(&a.rig);
    a
}

/// Compares `text` with the golden file `name` (or rewrites it when SPINERIG_UPDATE_GOLDEN is set).
fn assert_golden(name: &str, text: &str) {
    let path = golden(name);
    if std::env::var_os("SPINERIG_UPDATE_GOLDEN").is_some() {
        std::fs::write(&path, text).unwrap();
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}; run with SPINERIG_UPDATE_GOLDEN=1", path.display()));
    if want != text {
        let line = want.lines().zip(text.lines()).position(|(a, b)| a != b).map_or(want.lines().count().min(text.lines().count()), |l| l);
        panic!(
            "{} differs from the writer's output at line {}:\n  golden:  {:?}\n  written: {:?}\n(review, then SPINERIG_UPDATE_GOLDEN=1 cargo test usd)",
            path.display(),
            line + 1,
            want.lines().nth(line),
            text.lines().nth(line)
        );
    }
}

#[test]
fn small_animated_asset_matches_the_golden_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("small.usda");
    write_usda_file(&path, &small_asset(true)).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert_golden("small.usda", &text);
}

#[test]
fn static_pose_matches_the_golden_file() {
    let mut buf = Vec::new();
    write_usda(&mut buf, &small_asset(false)).unwrap();
    assert_golden("small_pose.usda", std::str::from_utf8(&buf).unwrap());
}

#[test]
fn small_asset_with_blend_shapes_matches_the_golden_file() {
    assert_golden("small_blendshapes.usda", &usda_text(&small_asset_with_morphs(true), "x").unwrap());
}

/// The float list of `attr` at time code `key` (`None`: its default value) in the first block holding it.
fn float_list(text: &str, attr: &str, key: Option<&str>) -> Vec<f32> {
    let line = match key {
        None => text.lines().find(|l| l.trim_start().starts_with(&format!("float[] {attr} = ["))).expect("default value").to_string(),
        Some(k) => {
            let block = &text[text.find(&format!("float[] {attr}.timeSamples")).expect("samples")..];
            block.lines().find(|l| l.trim_start().starts_with(&format!("{k}: ["))).expect("sample").to_string()
        }
    };
    let open = line.find(" = [").map(|i| i + 4).or_else(|| line.find(": [").map(|i| i + 3)).unwrap();
    let inner = &line[open..line.rfind(']').unwrap()];
    inner.split(", ").map(|x| x.parse().unwrap_or_else(|e| panic!("{x:?} in {line:?}: {e}"))).collect()
}

#[test]
fn blend_shapes_follow_the_layout_and_the_weights_are_the_assets() {
    let asset = small_asset_with_morphs(true);
    let text = usda_text(&asset, "x").unwrap();
    let names = "[\"flex_L3_L4\", \"ext_L3_L4\", \"flex_L4_L5\", \"ext_L4_L5\", \"flex_L5_S1\", \"ext_L5_S1\"]";
    assert!(text.contains(&format!("        uniform token[] skel:blendShapes = {names}\n")));
    assert!(text.contains(&format!("            uniform token[] blendShapes = {names}\n")));
    assert!(text.contains("rel skel:blendShapeTargets = [</spinerig/torso/flex_L3_L4>, </spinerig/torso/ext_L3_L4>, "));
    assert_eq!(text.matches("def BlendShape \"").count(), 6);
    // The BlendShapes are children of the Mesh: after its opening, before the root's closing brace.
    let mesh = text.find("def Mesh \"torso\"").unwrap();
    assert!(text.find("def BlendShape \"flex_L3_L4\"").unwrap() > mesh);
    assert!(text.contains("uniform int[] pointIndices = [2, 3, 6, 7]\n"));
    assert!(text.contains("uniform vector3f[] offsets = [(-0.001, 0, -0.001), (0.001, 0, -0.001), (-0.001, 0, 0.001), (0.001, 0, 0.001)]"));
    // One weight sample per key, at the rotations' time codes, equal to the asset's weights (1e-6).
    assert_eq!(text.matches("\n                2: [").count(), 2, "rotations and blendShapeWeights at key 2");
    let anim = &asset.animations[0];
    for k in 0..anim.frames() {
        let got = float_list(&text, "blendShapeWeights", Some(&k.to_string()));
        let want = asset.animation_morph_weights(anim, k);
        assert_eq!(got.len(), 6);
        assert!(got.iter().zip(&want).all(|(a, b)| (a - b).abs() <= 1e-6), "key {k}: {got:?} vs {want:?}");
    }
    assert!(float_list(&text, "blendShapeWeights", Some("1")).iter().any(|&w| w > 0.1), "the bent key weighs some shape");
    // The static pose: default weights plus the same single sample at 0, like its rotations.
    let pose = small_asset_with_morphs(false);
    let text = usda_text(&pose, "x").unwrap();
    let want = pose.morph_weights(&pose.pose);
    assert!(want.iter().any(|&w| w > 0.0));
    for got in [float_list(&text, "blendShapeWeights", None), float_list(&text, "blendShapeWeights", Some("0"))] {
        assert!(got.iter().zip(&want).all(|(a, b)| (a - b).abs() <= 1e-6) && got.len() == want.len(), "{got:?} vs {want:?}");
    }
    // Without morphs none of it is written.
    let plain = usda_text(&small_asset(true), "x").unwrap();
    assert!(!plain.contains("blendShape") && !plain.contains("BlendShape"));
}

#[test]
fn inconsistent_morphs_are_refused() {
    let mut a = small_asset_with_morphs(true);
    a.morphs[1].indices[0] = 8;
    let e = usda_text(&a, "f.usda").unwrap_err().to_string();
    assert!(e.contains("morphs[1] (ext_L3_L4).indices[0]"), "{e}");
    let mut a = small_asset_with_morphs(true);
    a.morphs[2].offsets.pop();
    assert!(usda_text(&a, "f.usda").unwrap_err().to_string().contains("morphs[2]"));
    let mut a = small_asset_with_morphs(true);
    a.morphs.pop();
    assert!(usda_text(&a, "f.usda").unwrap_err().to_string().contains("5 morphs"));
    let mut a = small_asset_with_morphs(false);
    a.morphs[0].offsets[0].x = f32::NAN;
    assert!(usda_text(&a, "f.usda").unwrap_err().to_string().contains("offsets"));
}

#[test]
fn stream_and_file_writers_agree_and_are_deterministic() {
    let asset = small_asset(true);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.usda");
    write_usda_file(&path, &asset).unwrap();
    let mut buf = Vec::new();
    write_usda(&mut buf, &asset).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), buf);
    assert_eq!(usda_text(&asset, "x").unwrap().as_bytes(), &buf[..]);
}

#[test]
fn layout_follows_the_documented_conventions() {
    let text = usda_text(&small_asset(true), "x").unwrap();
    for needle in [
        "defaultPrim = \"spinerig\"",
        "upAxis = \"Y\"",
        "metersPerUnit = 1\n",
        "timeCodesPerSecond = 10\n",
        "startTimeCode = 0\n",
        "endTimeCode = 2\n",
        "def SkelRoot \"spinerig\"",
        "uniform token[] joints = [\"sacrum\", \"sacrum/L5_S1\", \"sacrum/L5_S1/L4_L5\", \"sacrum/L5_S1/L4_L5/L3_L4\"]",
        "rel skel:animationSource = </spinerig/skeleton/nod_and_twist>",
        "def SkelAnimation \"nod_and_twist\"",
        "quatf[] rotations.timeSamples",
        "custom double3 spinerig:target.timeSamples",
        "primvars:skel:geomBindTransform",
        "rel skel:skeleton = </spinerig/skeleton>",
    ] {
        assert!(text.contains(needle), "missing `{needle}`");
    }
    // Exactly one key line per key in each time-sampled attribute; three arrays of 4 joints.
    assert_eq!(text.matches("\n                2: ").count(), 2);
    assert!(!text.contains("head"), "the head end site is not a UsdSkel joint");
    assert!(!text.contains("-0,") && !text.contains("-0)") && !text.contains("NaN"));
}

#[test]
fn several_clips_bind_the_first() {
    let mut asset = small_asset(true);
    let mut second = asset.animations[0].clone();
    second.name = "nod and twist".into(); // same name: the prim name must be made unique
    asset.animations.push(second);
    let text = usda_text(&asset, "x").unwrap();
    assert_eq!(text.matches("def SkelAnimation").count(), 2);
    assert!(text.contains("def SkelAnimation \"nod_and_twist_2\""));
    assert!(text.contains("rel skel:animationSource = </spinerig/skeleton/nod_and_twist>"));
}

#[test]
fn failed_write_leaves_the_old_file_and_no_temporary() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("keep.usda");
    std::fs::write(&path, "old content").unwrap();
    let mut bad = small_asset(true);
    bad.animations[0].rotations[1] = Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0);
    let err = write_usda_file(&path, &bad).unwrap_err().to_string();
    assert!(err.contains("keep.usda") && err.contains("rotations[1]"), "{err}");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "old content");
    let entries: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(entries.len(), 1, "temporary files left behind: {entries:?}");
    // A directory that does not exist: an error naming the file, nothing created.
    let missing = dir.path().join("no/such/dir/x.usda");
    let err = write_usda_file(&missing, &small_asset(true)).unwrap_err().to_string();
    assert!(err.contains("x.usda"), "{err}");
    assert!(!missing.exists());
}

#[test]
fn successful_write_replaces_the_old_file_whole() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("new.usda");
    std::fs::write(&path, "old content that is longer than nothing").unwrap();
    write_usda_file(&path, &small_asset(false)).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("#usda 1.0\n") && text.ends_with("}\n"));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn inconsistent_assets_are_refused() {
    let mut a = small_asset(true);
    a.animations[0].rotations.pop();
    assert!(usda_text(&a, "f.usda").unwrap_err().to_string().contains("rotations"));
    let mut a = small_asset(true);
    a.torso.indices.push(99);
    assert!(usda_text(&a, "f.usda").unwrap_err().to_string().contains("torso.indices"));
    let mut a = small_asset(true);
    a.torso.joints[0][0] = 4; // the head (node n + 1) carries no skin
    assert!(usda_text(&a, "f.usda").unwrap_err().to_string().contains("torso.joints[0]"));
    let mut a = small_asset(false);
    a.pose.pop();
    assert!(usda_text(&a, "f.usda").unwrap_err().to_string().contains("pose"));
}

/// The `spinerig:target` values of the first SkelAnimation block of a stage, in order.
fn targets_of(text: &str) -> Vec<[f64; 3]> {
    let block = &text[text.find("spinerig:target.timeSamples").expect("targets")..];
    let block = &block[..block.find('}').unwrap()];
    block
        .lines()
        .skip(1)
        .filter_map(|l| l.split_once(": ("))
        .map(|(_, v)| {
            let v: Vec<f64> = v.trim_end_matches("),").split(", ").map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect()
}

#[test]
fn pose_cli_writes_a_usda_with_mesh_and_the_bend_sums() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fig1.usda");
    let p = path.to_str().unwrap();
    super::common::run_ok(&["pose", "--rig", "male-95", "--target", "-52,58,-7", "-o", p]);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("def Mesh \"torso\"") && text.contains("def SkelAnimation \"pose\""));
    assert!(text.contains("custom string spinerig:rig = \"male-95\""));
    // The bend reaches Figure 1's flexion and lateral targets; the stage records the sums it wrote.
    let t = targets_of(&text);
    assert_eq!(t.len(), 1);
    assert!((t[0][0] + 52.0).abs() < 1e-6 && (t[0][2] + 7.0).abs() < 1e-6, "{t:?}");
}

#[test]
fn bake_cli_writes_one_skelanimation_per_clip_on_one_time_line() {
    let dir = tempfile::tempdir().unwrap();
    // A second clip at 24 keys per second: the stage runs at the first clip's 30 codes per second, so
    // key k of the second clip sits at time code k * 30 / 24.
    let clip = dir.path().join("slow.json");
    let breathing = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/rigs/clips/breathing.json")).unwrap();
    let slow = breathing.replacen("\"name\": \"breathing\"", "\"name\": \"slow breath\", \"fps\": 24", 1);
    std::fs::write(&clip, slow).unwrap();
    let path = dir.path().join("two.usda");
    super::common::run_ok(&["bake", "breathing", clip.to_str().unwrap(), "--quiet", "-o", path.to_str().unwrap()]);
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.matches("def SkelAnimation").count(), 2);
    assert!(text.contains("rel skel:animationSource = </spinerig/skeleton/breathing>"));
    assert!(text.contains("def SkelAnimation \"slow_breath\"") && text.contains("spinerig:clip = \"slow breath\""));
    assert!(text.contains("timeCodesPerSecond = 30\n") && text.contains("endTimeCode = 150\n"));
    // 5 s at 24 fps: keys 0..=120, key 1 at time code 1.25, the last at 150.
    let second = &text[text.find("def SkelAnimation \"slow_breath\"").unwrap()..];
    assert!(second.contains("\n                1.25: [") && second.contains("\n                150: ["));
    assert_eq!(targets_of(second).len(), 121);
}
