//! The breathing shape: sized from the cited chest expansion, clean (no folds), animated by the
//! breathing clip's keys and written into glTF and USD.

use glam::Vec3;
use spinerig::asset::Asset;
use spinerig::bind::{self, BindOptions};
use spinerig::body::Figure;
use spinerig::breath::{self, LOWER_EXPANSION, Levels, UPPER_EXPANSION};
use spinerig::clip::{self, Clip, Length};
use spinerig::corrective::{self, Morph};
use spinerig::meshcheck::Baseline;
use spinerig::pose::{Skeleton, rotation_angles};
use spinerig::rig::{Angles, BUILTIN_RIGS, Rig};
use spinerig::torso::{self, SkinMode, TorsoMesh};

use crate::common::run_ok;

/// Perimeter of the convex hull of the points where the plane at height `y` cuts the edges of the
/// triangles whose vertices all lie in `keep` (measured here independently of the library's own).
fn tape(positions: &[Vec3], indices: &[u32], keep: &[bool], y: f64) -> f64 {
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for t in indices.chunks_exact(3).filter(|t| t.iter().all(|&i| keep[i as usize])) {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            let (a, b) = (positions[a as usize].as_dvec3(), positions[b as usize].as_dvec3());
            if (a.y - y) * (b.y - y) < 0.0 {
                let p = a.lerp(b, (y - a.y) / (b.y - a.y));
                pts.push((p.x, p.z));
            }
        }
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let half = |it: &mut dyn Iterator<Item = (f64, f64)>| {
        let mut h: Vec<(f64, f64)> = Vec::new();
        for p in it {
            while h.len() >= 2 && cross(h[h.len() - 2], h[h.len() - 1], p) <= 0.0 {
                h.pop();
            }
            h.push(p);
        }
        h
    };
    let (lower, upper) = (half(&mut pts.iter().copied()), half(&mut pts.iter().rev().copied()));
    let hull: Vec<(f64, f64)> = lower[..lower.len() - 1].iter().chain(&upper[..upper.len() - 1]).copied().collect();
    (0..hull.len()).map(|i| (hull[i].0 - hull[(i + 1) % hull.len()].0).hypot(hull[i].1 - hull[(i + 1) % hull.len()].1)).sum()
}

fn breath_morph(asset: &Asset) -> &Morph {
    assert!(asset.has_breath());
    asset.morphs.last().unwrap()
}

/// Checks one mesh's breathing shape: the circumference at the two levels grows by the cited amounts
/// (±10 %) from weight 0 to 1, and full inspiration makes no new fold or self-intersection.
fn check_shape(label: &str, rig: &Rig, skel: &Skeleton, mesh: &TorsoMesh, morph: &Morph) {
    let lv = Levels::of(rig, skel);
    let keep: Vec<bool> = breath::torso_share(skel, mesh).iter().map(|&s| s >= 0.5).collect();
    let full = corrective::apply(&mesh.positions, std::slice::from_ref(morph), &[1.0]);
    for (level, y, cited) in [("upper", lv.upper, UPPER_EXPANSION), ("lower", lv.lower, LOWER_EXPANSION)] {
        let (c0, c1) = (tape(&mesh.positions, &mesh.indices, &keep, y), tape(&full, &mesh.indices, &keep, y));
        println!("{label}: {level} chest at {y:.3} m: {:.1} → {:.1} mm (+{:.1} mm; cited {:.0} mm)", c0 * 1e3, c1 * 1e3, (c1 - c0) * 1e3, cited * 1e3);
        assert!(((c1 - c0) / cited - 1.0).abs() <= 0.10, "{label} {level}: grows {:.1} mm, cited {:.1} mm", (c1 - c0) * 1e3, cited * 1e3);
    }
    let base = Baseline::new(&mesh.positions, &mesh.indices);
    let q = base.check(&full);
    println!("{label}: full inspiration {q:?}");
    assert_eq!((q.folds, q.intersections), (0, 0), "{label}: {q:?}");
    assert!(q.volume_change > 0.0 && q.volume_change < 0.06, "{label}: inspiration changes the volume by {:+.2} %", q.volume_change * 100.0);
}

/// On every built-in rig's asset mesh and on the bound MakeHuman figure.
#[test]
fn breathing_shape_expands_the_chest_by_the_cited_amounts_without_folds() {
    for name in BUILTIN_RIGS {
        let rig = Rig::resolve(name).unwrap();
        let asset = Asset::posed(rig.clone(), &rig.rest_pose(), SkinMode::Smooth).unwrap();
        check_shape(&format!("{name} asset"), &rig, &asset.skeleton, &asset.torso, breath_morph(&asset));
        let fig = Figure::build(&rig);
        let opts = BindOptions { sacrum_height: Some(rig.anthropometry.sacrum_height), head_site: Some(fig.top), ..BindOptions::for_rig(&rig) };
        let b = bind::bind(&fig.character, &fig.spine, &rig, &opts).unwrap();
        let morph = breath::build(&rig, &b.skeleton, &b.mesh).expect("the figure has a torso at both levels");
        check_shape(&format!("{name} figure"), &rig, &b.skeleton, &b.mesh, &morph);
        // The arms, head and legs stay where they are.
        let share = breath::torso_share(&b.skeleton, &b.mesh);
        assert!(morph.indices.iter().all(|&i| share[i as usize] > 0.3), "{name}: only torso skin moves");
    }
    // The slices skin carries no morphs at all.
    let rig = Rig::resolve("male-95").unwrap();
    assert!(Asset::posed(rig.clone(), &rig.rest_pose(), SkinMode::Slices).unwrap().morphs.is_empty());
}

/// The baked breathing clip carries one weight per key that follows its keys (0 at 0 s, 1 at 1.6 s,
/// 0 from 4.0 s, monotone between), and the skinned, morphed torso stays clean over every frame.
#[test]
fn breathing_clip_animates_the_weight_in_step_with_its_keys() {
    for name in BUILTIN_RIGS {
        let rig = Rig::resolve(name).unwrap();
        let anim = clip::bake(&rig, &Clip::builtin("breathing").unwrap(), 30, Length::Cycles(1), &mut |_, _| {}).unwrap();
        let w = &anim.breath;
        assert_eq!(w.len(), anim.frames());
        assert_eq!((w[0], w[48], w[120], w[150]), (0.0, 1.0, 0.0, 0.0), "{name}: keys at 0, 1.6, 4.0 and 5.0 s");
        assert!(w[..=48].windows(2).all(|p| p[1] > p[0]) && w[48..=120].windows(2).all(|p| p[1] < p[0]), "{name}: {w:?}");
        assert!(w[120..].iter().all(|&x| x == 0.0));
        let asset = Asset::posed(rig.clone(), &rig.rest_pose(), SkinMode::Smooth).unwrap();
        let base = Baseline::new(&asset.torso.positions, &asset.torso.indices);
        let bind_world = asset.skeleton.pose_world(&rig.rest_pose());
        let mut worst = 0.0f64;
        for (k, &wk) in w.iter().enumerate() {
            let weights = asset.animation_morph_weights(&anim, k);
            assert_eq!(*weights.last().unwrap(), wk);
            let pose: Vec<Angles> = anim.frame(k).iter().map(|q| rotation_angles(q.as_dquat())).collect();
            let mut m = asset.torso.clone();
            m.positions = corrective::apply(&asset.torso.positions, &asset.morphs, &weights);
            let q = base.check(&torso::skin(&m, &bind_world, &asset.skeleton.pose_world(&pose)));
            assert_eq!((q.folds, q.intersections), (0, 0), "{name} breathing key {k}: {q:?}");
            worst = worst.max(q.volume_change);
        }
        println!("{name}: breathing, largest volume gain {:.2} %", worst * 100.0);
        // A clip without `breath` animates none.
        let roll = clip::bake(&rig, &Clip::builtin("roll").unwrap(), 30, Length::Cycles(1), &mut |_, _| {}).unwrap();
        assert!(roll.breath.is_empty());
        assert_eq!(*asset.animation_morph_weights(&roll, 3).last().unwrap(), 0.0);
    }
}

/// A key's `breath` is validated like the other fields; keys without one hold the value before.
#[test]
fn breath_keys_are_validated_and_held() {
    let clip = |keys: &str| Clip::from_json(&format!(r#"{{"keys": [{keys}]}}"#), "c.json", "c");
    let mv = r#""moves": [{"offset": {"flexion": 0}}]"#;
    for bad in ["1.5", "-0.1"] {
        let e = clip(&format!(r#"{{"time": 0, {mv}}}, {{"time": 1, "breath": {bad}, {mv}}}"#)).unwrap_err().to_string();
        assert!(e.contains("c.json") && e.contains("keys[1].breath") && e.contains("0 (breathed out) to 1"), "{e}");
    }
    assert!(clip(&format!(r#"{{"time": 0, "breath": "deep", {mv}}}, {{"time": 1, {mv}}}"#)).is_err());
    let c = clip(&format!(r#"{{"time": 0, {mv}}}, {{"time": 1, "breath": 0.5, {mv}}}, {{"time": 2, {mv}}}, {{"time": 3, "breath": 0.1, {mv}}}"#)).unwrap();
    let rig = Rig::default_rig();
    let a = clip::bake(&rig, &c, 10, Length::Cycles(1), &mut |_, _| {}).unwrap();
    // Starts at the first value a key sets, holds it from 1 to 2 s, then eases to 0.1.
    assert_eq!((a.breath[0], a.breath[10], a.breath[15], a.breath[20], a.breath[30]), (0.5, 0.5, 0.5, 0.5, 0.1));
    assert!(a.breath[25] < 0.5 && a.breath[25] > 0.1);
}

fn float_list(line: &str) -> Vec<f32> {
    let inner = &line[line.find('[').unwrap() + 1..line.rfind(']').unwrap()];
    inner.split(", ").map(|x| x.parse().unwrap()).collect()
}

/// `bake breathing` writes the shape as the last glTF morph target (named in `targetNames`) with its
/// weight in the animation's weights channel, and as a USD BlendShape weighted in the SkelAnimation.
#[test]
fn bake_writes_the_breathing_weight_into_gltf_and_usd() {
    let dir = tempfile::tempdir().unwrap();
    let (glb, usda) = (dir.path().join("b.glb"), dir.path().join("b.usda"));
    run_ok(&["bake", "breathing", "--rig", "female-5", "--quiet", "-o", glb.to_str().unwrap(), "-o", usda.to_str().unwrap()]);
    let rig = Rig::resolve("female-5").unwrap();
    let anim = clip::bake(&rig, &Clip::builtin("breathing").unwrap(), 30, Length::Cycles(1), &mut |_, _| {}).unwrap();
    let (doc, buffers, _) = gltf::import(&glb).unwrap();
    let mesh = doc.meshes().next().unwrap();
    let targets = mesh.primitives().next().unwrap().morph_targets().count();
    let names: serde_json::Value = serde_json::from_str(mesh.extras().as_ref().unwrap().get()).unwrap();
    assert_eq!(names["targetNames"][targets - 1], "breath");
    let gl = doc.animations().next().unwrap();
    let ch = gl.channels().find(|c| c.target().property() == gltf::animation::Property::MorphTargetWeights).unwrap();
    let gltf::animation::util::ReadOutputs::MorphTargetWeights(mw) = ch.reader(|b| Some(&buffers[b.index()])).read_outputs().unwrap() else { panic!() };
    let mw: Vec<f32> = mw.into_f32().collect();
    let file_breath: Vec<f32> = (0..anim.frames()).map(|k| mw[k * targets + targets - 1]).collect();
    assert_eq!(file_breath, anim.breath);
    let text = std::fs::read_to_string(&usda).unwrap();
    assert!(text.contains("def BlendShape \"breath\""));
    let anim_at = text.find("def SkelAnimation \"breathing\"").unwrap();
    let block = &text[anim_at + text[anim_at..].find("float[] blendShapeWeights.timeSamples").unwrap()..];
    let tokens = text[anim_at..].lines().find(|l| l.trim_start().starts_with("uniform token[] blendShapes")).unwrap();
    assert!(tokens.trim_end().ends_with("\"breath\"]"), "{tokens}");
    let rows: Vec<Vec<f32>> = block.lines().skip(1).take(anim.frames()).map(float_list).collect();
    for (k, row) in rows.iter().enumerate() {
        assert!((row.last().unwrap() - anim.breath[k]).abs() <= 1e-6, "key {k}: {row:?}");
    }
}
