//! The built-in body (MakeHuman CC0, fitted to ANSUR II) and the binding of a skinned character to the
//! vertebral chain.

use glam::{DAffine3, DVec3};
use spinerig::Rig;
use spinerig::bind::{self, BindOptions};
use spinerig::body::{Figure, SPINE_BONES};
use spinerig::torso::SkinMode;

use crate::common::run_ok;

const RIGS: [&str; 3] = ["adult-average", "male-95", "female-5"];

fn assert_within_3_percent(label: &str, fig: &Figure) {
    for ((m, v), (_, t)) in fig.measured.rows().into_iter().zip(fig.targets.rows()) {
        assert!(t > 0.0 && v.is_finite(), "{label} {m}: {v} vs {t}");
        assert!((v / t - 1.0).abs() <= 0.03, "{label} {m}: mesh {:.1} mm, target {:.1} mm ({:+.2} %)", v * 1e3, t * 1e3, (v / t - 1.0) * 100.0);
    }
}

/// The sample's mean body weight at the rig's stature ± `sds` residual SDs (kg).
fn weight_at(rig: &Rig, sds: f64) -> f64 {
    let a = &rig.anthropometry;
    let w = &a.model.weight_on_stature;
    w.intercept + w.per_stature * a.stature + sds * w.sd
}

/// Every measurement of the built mesh within 3 % of the rig's own anthropometry, on every built-in
/// rig, and for a light and a heavy body of its sample (its mean weight at that stature ∓ one residual
/// SD) and a shorter and taller one.
#[test]
fn measurements_match_targets_within_3_percent() {
    for name in RIGS {
        let rig = Rig::resolve(name).unwrap();
        let fig = Figure::build(&rig);
        assert_eq!(fig.targets.chest_circumference, rig.anthropometry.chest_circumference);
        assert_eq!(fig.targets.biacromial_breadth, rig.anthropometry.shoulder_breadth);
        assert_within_3_percent(name, &fig);
        for sds in [-1.0, 1.0] {
            let w = weight_at(&rig, sds);
            let body = rig.with_body(None, Some(w), name).unwrap();
            let fig = Figure::build(&body);
            assert_eq!(fig.targets.waist_circumference, body.anthropometry.waist_circumference);
            assert_within_3_percent(&format!("{name} at {w:.1} kg"), &fig);
        }
        for k in [0.95, 1.05] {
            let body = rig.with_body(Some(rig.anthropometry.stature * k), None, name).unwrap();
            assert_within_3_percent(&format!("{name} at stature x{k}"), &Figure::build(&body));
        }
    }
}

/// The body follows the rig's weight: a heavier body (same stature) has a larger waist circumference
/// and a larger waist breadth, across the sample's weights; the sex comes from the rig's sample.
#[test]
fn heavier_weight_gives_a_larger_waist() {
    for name in RIGS {
        let rig = Rig::resolve(name).unwrap();
        let mut last: Option<(f64, f64, f64)> = None;
        for sds in [-2.0, -1.0, 0.0, 1.0, 2.0] {
            let w = weight_at(&rig, sds);
            let fig = Figure::build(&rig.with_body(None, Some(w), name).unwrap());
            let (c, b) = (fig.measured.waist_circumference, fig.measured.waist_breadth);
            if let Some((w0, c0, b0)) = last {
                assert!(c > c0 + 0.01 && b > b0, "{name}: waist {:.1} mm at {w:.1} kg, {:.1} mm at {w0:.1} kg", c * 1e3, c0 * 1e3);
            }
            last = Some((w, c, b));
        }
    }
    let male = Rig::resolve("male-95").unwrap();
    let female = Rig::resolve("female-5").unwrap();
    assert_eq!(spinerig::body::male_share(&male), 1.0);
    assert_eq!(spinerig::body::male_share(&female), 0.0);
    assert_eq!(spinerig::body::male_share(&Rig::resolve("adult-average").unwrap()), 0.5);
    // The same rig renamed keeps its sex: it comes from the body model, not the name.
    let mut renamed = female.clone();
    renamed.name = "male-like-name".into();
    assert_eq!(spinerig::body::male_share(&renamed), 0.0);
}

/// `spinerig body --weight` and `--stature` re-size the body the report measures.
#[test]
fn body_report_follows_weight_and_stature() {
    let waist = |args: &[&str]| -> (f64, f64) {
        let mut a = vec!["body", "--rig", "male-95", "--json"];
        a.extend_from_slice(args);
        let v: serde_json::Value = serde_json::from_str(&run_ok(&a)).unwrap();
        let row = v["measurements"].as_array().unwrap().iter().find(|r| r["name"] == "waist_circumference").unwrap().clone();
        (row["value"].as_f64().unwrap(), row["target"].as_f64().unwrap())
    };
    let (v0, t0) = waist(&[]);
    let (v1, t1) = waist(&["--weight", "110"]);
    let (v2, t2) = waist(&["--stature", "1.7"]);
    assert!(t1 > t0 + 0.05 && v1 > v0 + 0.05, "{t0} {t1} {v0} {v1}");
    assert!(t2 < t0 && v2 < v0, "{t0} {t2}");
    for (v, t) in [(v0, t0), (v1, t1), (v2, t2)] {
        assert!((v / t - 1.0).abs() < 0.03);
    }
}

/// The report's JSON carries one row per measurement, with the value, target and relative error.
#[test]
fn body_report_json() {
    let out = run_ok(&["body", "--rig", "male-95", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let rows = v["measurements"].as_array().unwrap();
    assert_eq!(rows.len(), 18);
    for r in rows {
        let (value, target, error) = (r["value"].as_f64().unwrap(), r["target"].as_f64().unwrap(), r["error"].as_f64().unwrap());
        assert!((value / target - 1.0 - error).abs() < 1e-9, "{r}");
    }
    assert!(run_ok(&["body", "--rig", "female-5"]).contains("buttock_circumference"));
}

fn bound(name: &str, mode: SkinMode) -> (Rig, Figure, bind::Bound) {
    let rig = Rig::resolve(name).unwrap();
    let fig = Figure::build(&rig);
    let opts = BindOptions { mode, sacrum_height: Some(rig.anthropometry.sacrum_height), head_site: Some(fig.top), ..BindOptions::for_rig(&rig) };
    let b = bind::bind(&fig.character, &fig.spine, &rig, &opts).unwrap();
    (rig, fig, b)
}

/// Binding keeps the chain's names and order, keeps every non-spine bone's world rest transform, puts
/// the spine's share of each vertex on chain nodes only and leaves every other weight as it was.
#[test]
fn bind_splits_spine_weights_and_keeps_the_rest() {
    for mode in [SkinMode::Smooth, SkinMode::Slices] {
        let (rig, fig, b) = bound("adult-average", mode);
        let n = rig.joints.len();
        let skel = &b.skeleton;
        assert_eq!(skel.names[0], "sacrum");
        for j in 0..n {
            assert_eq!(skel.names[skel.node_of_joint(j)], rig.joints[j].name);
        }
        assert_eq!(skel.names[n + 1], "head");
        let world = skel.pose_world(&rig.rest_pose());
        let bones = &fig.character.bones;
        for (i, bone) in bones.iter().enumerate() {
            match b.bone_nodes[i] {
                None => assert!(SPINE_BONES.contains(&bone.name.as_str())),
                Some(node) => {
                    assert_eq!(skel.names[node], bone.name);
                    let d = world[node].translation - bone.rest.translation;
                    assert!(d.length() < 1e-9, "{} moved by {d}", bone.name);
                    let q = glam::DQuat::from_mat3(&world[node].matrix3);
                    assert!(q.angle_between(glam::DQuat::IDENTITY) < 1e-9, "{} turned", bone.name);
                }
            }
        }
        // Head and neck hang on the top joint, clavicles on thoracic vertebrae, thighs on the sacrum.
        let parent = |name: &str| skel.names[skel.parents[skel.find(name).unwrap()].unwrap()].clone();
        assert_eq!(parent("thigh_l"), "sacrum");
        assert!(parent("clavicle_l").contains('T'), "clavicle on {}", parent("clavicle_l"));
        let spine_ids: Vec<u16> = fig.spine.iter().map(|&s| s as u16).collect();
        let mesh = &fig.character.mesh;
        let mut moved = 0;
        for i in 0..mesh.positions.len() {
            let (j0, w0) = (mesh.joints[i], mesh.weights[i]);
            let (j1, w1) = (b.mesh.joints[i], b.mesh.weights[i]);
            let total: f32 = w1.iter().sum();
            assert!((total - 1.0).abs() < 1e-5, "vertex {i}: weights sum {total}");
            let spine0: f32 = (0..4).filter(|&k| spine_ids.contains(&j0[k])).map(|k| w0[k]).sum();
            let chain1: f32 = (0..4).filter(|&k| (j1[k] as usize) <= n).map(|k| w1[k]).sum();
            // Four influences are kept, so a vertex that gains a second slice may lose its smallest weight.
            assert!((spine0 - chain1).abs() < 0.15, "vertex {i}: spine share {spine0} became {chain1}");
            if (spine0 - chain1).abs() > 0.02 {
                moved += 1;
            }
            if mode == SkinMode::Slices && spine0 > 0.999 {
                assert_eq!(w1.iter().filter(|&&w| w > 0.0).count(), 1, "vertex {i} is in one rigid slice");
            }
        }
        assert!(moved * 100 < mesh.positions.len(), "{moved} vertices changed their spine share by more than 0.02");
        // The vertebral bodies sit back_depth in front of the back skin: the median over the chain
        // within 1 cm, every vertebra within 4 cm (the chain is rigid; the body's back curves its own way).
        let mut gaps = Vec::new();
        for v in 0..n - 1 {
            let (node, local) = skel.vertebra_center(&rig, v);
            let centre = world[node].transform_point3(local);
            let near = |p: &&glam::Vec3| (f64::from(p.y) - centre.y).abs() < 0.02 && f64::from(p.x).abs() < 0.02 && f64::from(p.z) < centre.z;
            let back = b.mesh.positions.iter().filter(near).map(|p| f64::from(p.z)).fold(f64::INFINITY, f64::min);
            gaps.push(centre.z - back - rig.anthropometry.back_depth);
        }
        gaps.sort_by(f64::total_cmp);
        assert!(gaps[gaps.len() / 2].abs() < 0.01, "{gaps:?}");
        assert!(gaps.iter().all(|g| g.abs() < 0.04), "{gaps:?}");
    }
}

/// Bad input to bind is an error naming the field, never a panic.
#[test]
fn bind_rejects_bad_input() {
    let rig = Rig::resolve("adult-average").unwrap();
    let fig = Figure::build(&rig);
    let opts = BindOptions::for_rig(&rig);
    let err = bind::bind(&fig.character, &[], &rig, &opts).unwrap_err().to_string();
    assert!(err.contains("spine"), "{err}");
    let err = bind::bind(&fig.character, &[999], &rig, &opts).unwrap_err().to_string();
    assert!(err.contains("999"), "{err}");
    let mut ch = fig.character.clone();
    ch.bones[5].name = "T4_T5".into();
    let err = bind::bind(&ch, &fig.spine, &rig, &opts).unwrap_err().to_string();
    assert!(err.contains("T4_T5"), "{err}");
    let mut ch = fig.character.clone();
    ch.bones.push(bind::Bone { name: "x".into(), parent: Some(500), rest: DAffine3::from_translation(DVec3::ZERO) });
    assert!(bind::bind(&ch, &fig.spine, &rig, &opts).is_err());
}

/// The default asset is the whole figure: the vertebral chain under its names, `head` the end site, the
/// neck, skull and limb bones, UVs and one skin over every node but `head`, corrective morphs on smooth
/// skin; its `.usda` has the same joints (every bone but `head`) with UVs as `primvars:st`; a posed
/// `.glb` stays under 3 MB.
#[test]
fn figure_is_the_default_asset_in_gltf_and_usd() {
    let dir = tempfile::tempdir().unwrap();
    let (glb, usda) = (dir.path().join("fig.glb"), dir.path().join("fig.usda"));
    run_ok(&["pose", "--rig", "male-95", "--target", "-52,58,-7", "-o", glb.to_str().unwrap(), "-o", usda.to_str().unwrap()]);
    let (doc, _, _) = gltf::import(&glb).unwrap();
    let names: Vec<String> = doc.nodes().map(|n| n.name().unwrap_or("").to_string()).collect();
    let rig = Rig::resolve("male-95").unwrap();
    let n = rig.joints.len();
    assert_eq!(names[0], "sacrum");
    assert_eq!(names[n + 1], "head");
    for (j, joint) in rig.joints.iter().enumerate() {
        assert_eq!(names[n - j], joint.name);
    }
    let bones = ["neck", "skull", "clavicle_l", "upperarm_r", "lowerarm_l", "hand_r", "thigh_l", "calf_r", "foot_l", "ball_r"];
    for b in bones {
        assert!(names.iter().any(|x| x == b), "{b} missing");
    }
    let skin = doc.skins().next().unwrap();
    let joints: Vec<String> = skin.joints().map(|j| j.name().unwrap().to_string()).collect();
    assert_eq!(joints.len(), names.len() - 2, "every node but head (and the mesh node) is a skin joint");
    assert!(!joints.contains(&"head".to_string()));
    let mesh = doc.meshes().next().unwrap();
    let prim = mesh.primitives().next().unwrap();
    assert!(prim.get(&gltf::Semantic::TexCoords(0)).is_some());
    let targets = mesh.extras().as_ref().map(|e| e.get().to_string()).unwrap_or_default();
    for j in &rig.joints {
        assert!(targets.contains(&format!("\"flex_{}\"", j.name)) && targets.contains(&format!("\"ext_{}\"", j.name)), "{targets}");
    }
    assert!(prim.morph_targets().count() >= 2 * n, "flex_/ext_ per joint");
    assert!(std::fs::metadata(&glb).unwrap().len() < 3_000_000);
    let text = std::fs::read_to_string(&usda).unwrap();
    assert!(text.contains("texCoord2f[] primvars:st"));
    let line = text.lines().find(|l| l.trim_start().starts_with("uniform token[] joints")).unwrap();
    assert_eq!(line.matches('"').count() / 2, joints.len(), "{line}");
    assert!(line.contains("/C7_T1/neck\"") && line.contains("/clavicle_l/upperarm_l\"") && !line.contains("head\""), "{line}");
    // `--body torso` keeps the torso-only asset on the bare chain.
    let t = dir.path().join("torso.glb");
    run_ok(&["pose", "--rig", "male-95", "--body", "torso", "-o", t.to_str().unwrap()]);
    let (doc, _, _) = gltf::import(&t).unwrap();
    assert_eq!(doc.nodes().count(), n + 3, "sacrum, the joints, head and the mesh node");
}
