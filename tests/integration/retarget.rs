//! `bake --skeleton`: the clips retargeted onto preset skeletons and onto a character file, read back
//! with the `gltf` crate and played by forward kinematics from the file alone.

use std::collections::HashMap;
use std::path::Path;

use glam::{DAffine3, DQuat, DVec3};

use crate::common::{run_err, run_ok};

/// One animation as read: its name, the rotation keys of each keyed node, the channels' paths.
type Keys = (String, HashMap<usize, Vec<DQuat>>, Vec<String>);

/// Nodes (local TRS) and, per animation, the rotation keys of each keyed node.
struct Played {
    names: Vec<String>,
    parents: Vec<Option<usize>>,
    rest: Vec<(DVec3, DQuat, DVec3)>,
    anims: Vec<Keys>,
}

fn read(path: &Path) -> Played {
    let (doc, buffers, _) = gltf::import(path).expect("the output reads back as glTF");
    let n = doc.nodes().len();
    let mut names = vec![String::new(); n];
    let mut parents = vec![None; n];
    let mut rest = vec![(DVec3::ZERO, DQuat::IDENTITY, DVec3::ONE); n];
    for node in doc.nodes() {
        names[node.index()] = node.name().unwrap_or_default().to_string();
        let (t, r, s) = node.transform().decomposed();
        rest[node.index()] = (DVec3::from(t.map(f64::from)), DQuat::from_array(r.map(f64::from)), DVec3::from(s.map(f64::from)));
        for c in node.children() {
            parents[c.index()] = Some(node.index());
        }
    }
    let mut anims = Vec::new();
    for a in doc.animations() {
        let mut keys = HashMap::new();
        let mut paths = Vec::new();
        for ch in a.channels() {
            let r = ch.reader(|b| Some(&buffers[b.index()]));
            paths.push(format!("{:?}", ch.target().property()));
            if let Some(gltf::animation::util::ReadOutputs::Rotations(rot)) = r.read_outputs() {
                keys.insert(ch.target().node().index(), rot.into_f32().map(|q| DQuat::from_array(q.map(f64::from))).collect());
            }
        }
        anims.push((a.name().unwrap_or_default().to_string(), keys, paths));
    }
    Played { names, parents, rest, anims }
}

impl Played {
    fn node(&self, name: &str) -> usize {
        self.names.iter().position(|n| n == name).unwrap_or_else(|| panic!("no node {name}"))
    }

    /// World transforms at key `k` of animation `a` (`None`: rest).
    fn world(&self, a: Option<usize>, k: usize) -> Vec<DAffine3> {
        let n = self.names.len();
        let mut out: Vec<Option<DAffine3>> = vec![None; n];
        fn get(p: &Played, a: Option<usize>, k: usize, i: usize, out: &mut Vec<Option<DAffine3>>) -> DAffine3 {
            if let Some(m) = out[i] {
                return m;
            }
            let (t, mut r, s) = p.rest[i];
            if let Some(keys) = a.and_then(|a| p.anims[a].1.get(&i)) {
                r = keys[k];
            }
            let local = DAffine3::from_scale_rotation_translation(s, r.normalize(), t);
            let m = match p.parents[i] {
                Some(q) => get(p, a, k, q, out) * local,
                None => local,
            };
            out[i] = Some(m);
            m
        }
        (0..n).map(|i| get(self, a, k, i, &mut out)).collect()
    }
}

#[test]
fn presets_key_rotations_only_and_keep_every_child_oriented_and_the_chain_on_its_ends() {
    let dir = tempfile::tempdir().unwrap();
    for (preset, spine, neck, clav) in [
        ("mixamo", vec!["mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2"], "mixamorig:Neck", "mixamorig:LeftShoulder"),
        ("ue5", vec!["spine_01", "spine_02", "spine_03", "spine_04", "spine_05"], "neck_01", "clavicle_l"),
        ("vrm", vec!["spine", "chest", "upperChest"], "neck", "leftShoulder"),
        ("unity", vec!["Spine", "Chest", "UpperChest"], "Neck", "LeftShoulder"),
    ] {
        let out = dir.path().join(format!("{preset}.glb"));
        let report = dir.path().join(format!("{preset}.json"));
        let text = run_ok(&["bake", "roll", "circle", "--skeleton", preset, "-o", out.to_str().unwrap(), "--report", report.to_str().unwrap()]);
        assert!(text.contains("worst group end"), "{text}");
        let p = read(&out);
        assert_eq!(p.anims.len(), 2, "{preset}: one animation per clip");
        let rep: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
        for (a, (name, keys, paths)) in p.anims.iter().enumerate() {
            // Rotations only, on the spine bones and their children, never on the hips.
            assert!(paths.iter().all(|x| x == "Rotation"), "{preset} {name}: {paths:?}");
            for b in spine.iter().chain([&neck, &clav]) {
                assert!(keys.contains_key(&p.node(b)), "{preset} {name}: {b} not keyed");
            }
            let r = &rep["animations"][a];
            assert_eq!(r["name"], name.as_str());
            // Play the file itself: every group end near the reference, every child exactly oriented.
            let rest = p.world(None, 0);
            let frames = keys.values().next().unwrap().len();
            let (mut worst_end, mut worst_child) = (0.0f64, 0.0f64);
            for k in 0..frames {
                let w = p.world(Some(a), k);
                for e in r["ends"].as_array().unwrap() {
                    let node = p.node(e["bone"].as_str().unwrap());
                    let want = DVec3::from_slice(&e["reference"][k].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect::<Vec<_>>());
                    worst_end = worst_end.max((w[node].translation - want).length());
                }
                for c in r["children"].as_array().unwrap() {
                    let node = p.node(c["bone"].as_str().unwrap());
                    let q: Vec<f64> = c["reference"][k].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
                    let want = DQuat::from_xyzw(q[0], q[1], q[2], q[3]);
                    let rot = |m: &DAffine3| m.to_scale_rotation_translation().1;
                    let got = rot(&w[node]) * rot(&rest[node]).inverse();
                    let d = (got * want.inverse()).normalize();
                    worst_child = worst_child.max(2.0 * d.xyz().length().atan2(d.w.abs()).to_degrees());
                }
            }
            assert!(worst_end <= 0.015, "{preset} {name}: a group end is {:.1} mm off", worst_end * 1e3);
            assert!(worst_child <= 0.01, "{preset} {name}: a child is {worst_child:.4}° off");
            assert!((worst_end - r["worst_end_m"].as_f64().unwrap()).abs() < 1e-4, "{preset} {name}: the report disagrees with the file");
        }
    }
}

#[test]
fn a_character_file_gets_the_clip_added_and_keeps_everything_else() {
    let dir = tempfile::tempdir().unwrap();
    // A skinned character to start from: the mixamo preset's own output (nodes, a skinned torso, a clip).
    let first = dir.path().join("first.glb");
    run_ok(&["bake", "breathing", "--skeleton", "mixamo", "-o", first.to_str().unwrap(), "--quiet"]);
    let second = dir.path().join("second.glb");
    let text = run_ok(&["bake", "breathing", "roll", "--skeleton", first.to_str().unwrap(), "-o", second.to_str().unwrap()]);
    assert!(text.contains("mixamorig:Spine 5, mixamorig:Spine1 6, mixamorig:Spine2 6"), "the nearest-joint grouping finds 5/6/6: {text}");
    let (a, ..) = gltf::import(&first).unwrap();
    let (b, ..) = gltf::import(&second).unwrap();
    assert_eq!(a.nodes().len(), b.nodes().len());
    assert_eq!(a.meshes().len(), b.meshes().len());
    let names: Vec<_> = b.animations().map(|x| x.name().unwrap_or_default().to_string()).collect();
    assert_eq!(names, ["breathing", "breathing.2", "roll"], "the old clip kept, the new ones added under unique names");
    // The first file's document survives as a prefix: same nodes, accessors and buffer views before the new ones.
    let ja: serde_json::Value =
        serde_json::from_slice(&gltf::Gltf::open(&first).unwrap().document.into_json().to_string_pretty().unwrap().into_bytes()).unwrap();
    let jb: serde_json::Value =
        serde_json::from_slice(&gltf::Gltf::open(&second).unwrap().document.into_json().to_string_pretty().unwrap().into_bytes()).unwrap();
    assert_eq!(ja["nodes"], jb["nodes"]);
    assert_eq!(ja["meshes"], jb["meshes"]);
    let na = ja["accessors"].as_array().unwrap().len();
    assert_eq!(ja["accessors"].as_array().unwrap()[..], jb["accessors"].as_array().unwrap()[..na]);
    // --spine names the chain explicitly (just hips and neck: the bones between come from the hierarchy).
    let third = dir.path().join("third.glb");
    run_ok(&[
        "bake",
        "circle",
        "--skeleton",
        first.to_str().unwrap(),
        "--spine",
        "mixamorig:Hips,mixamorig:Neck",
        "--groups",
        "6,6,5",
        "-o",
        third.to_str().unwrap(),
        "--quiet",
    ]);
}

#[test]
fn files_without_a_spine_or_not_gltf_fail_saying_what_was_looked_for_and_how_to_name_it() {
    let dir = tempfile::tempdir().unwrap();
    let not = dir.path().join("not.glb");
    std::fs::write(&not, b"hello").unwrap();
    let out = dir.path().join("o.glb");
    let e = run_err(&["bake", "roll", "--skeleton", not.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(e.contains("is not a glTF 2.0 file"), "{e}");
    // A vertebral asset has no hips or neck bone.
    let plain = dir.path().join("plain.glb");
    run_ok(&["pose", "-o", plain.to_str().unwrap()]);
    let e = run_err(&["bake", "roll", "--skeleton", plain.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(e.contains("looked for") && e.contains("Hips") && e.contains("--spine HIPS,SPINE,...,NECK"), "{e}");
    let e = run_err(&["bake", "roll", "--skeleton", plain.to_str().unwrap(), "--spine", "nope,neck", "-o", out.to_str().unwrap()]);
    assert!(e.contains("`nope`") && e.contains("--spine"), "{e}");
    let e = run_err(&["bake", "roll", "--skeleton", "mixamo", "--groups", "5,6,5", "-o", out.to_str().unwrap()]);
    assert!(e.contains("summing to 17") && e.contains("--groups"), "{e}");
    let e = run_err(&["bake", "roll", "--skeleton", "mixamo", "-o", dir.path().join("x.usda").to_str().unwrap()]);
    assert!(e.contains(".glb"), "{e}");
    let e = run_err(&["bake", "roll", "--skeleton", "nosuch", "-o", out.to_str().unwrap()]);
    assert!(e.contains("mixamo, ue5, vrm, unity"), "{e}");
    assert!(!out.exists(), "nothing written on errors");
}

#[test]
fn onto_a_bound_character_adds_the_clips_and_poses_its_chain_keeping_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    // spinerig's own asset is a bound character: the vertebral chain in a skinned mesh with correctives.
    let base = dir.path().join("base.glb");
    run_ok(&["pose", "-o", base.to_str().unwrap()]);
    let out = dir.path().join("onto.glb");
    run_ok(&["bake", "breathing", "roll", "--onto", base.to_str().unwrap(), "-o", out.to_str().unwrap(), "--quiet"]);
    let p = read(&out);
    let names: Vec<&str> = p.anims.iter().map(|a| a.0.as_str()).collect();
    assert_eq!(names, ["breathing", "roll"]);
    let doc = gltf::Gltf::open(&out).unwrap();
    let rig = spinerig::Rig::default_rig();
    for (a, anim) in doc.animations().enumerate() {
        // Every joint keyed; the corrective morphs keyed on the mesh node; the recorded targets met.
        assert!(anim.channels().any(|c| c.target().property() == gltf::animation::Property::MorphTargetWeights));
        let targets = anim.extras().as_ref().map(|r| serde_json::from_str::<serde_json::Value>(r.get()).unwrap()).unwrap()["spinerig"]["targets"].clone();
        let keys = &p.anims[a].1;
        let frames = targets.as_array().unwrap().len();
        for k in (0..frames).step_by(7) {
            let mut sum = [0.0f64; 3];
            for j in &rig.joints {
                let q = keys[&p.node(&j.name)][k];
                let (y, x, z) = q.to_euler(glam::EulerRot::YXZ);
                sum[0] += x.to_degrees();
                sum[1] += y.to_degrees();
                sum[2] += z.to_degrees();
            }
            for d in 0..3 {
                assert!((sum[d] - targets[k][d].as_f64().unwrap()).abs() < 0.01, "key {k}: {sum:?} vs {}", targets[k]);
            }
        }
    }
    let (a, ..) = gltf::import(&base).unwrap();
    let (b, ..) = gltf::import(&out).unwrap();
    assert_eq!(a.nodes().len(), b.nodes().len());
    // A pose onto it sets the chain's rotations and records the sums.
    let posed = dir.path().join("posed.glb");
    run_ok(&["pose", "--target", "-52,58,-7", "--onto", base.to_str().unwrap(), "-o", posed.to_str().unwrap()]);
    let p = read(&posed);
    let (y, x, _) = p.rest[p.node("T6_T7")].1.to_euler(glam::EulerRot::YXZ);
    assert!(x.abs() + y.abs() > 1e-3, "the pose reached the joints");
    // An unbound file is refused with what to do.
    let e = run_err(&["bake", "roll", "--onto", dir.path().join("first.glb").to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(!e.contains("panicked"), "{e}");
    let mix = dir.path().join("mixamo.glb");
    run_ok(&["bake", "roll", "--skeleton", "mixamo", "-o", mix.to_str().unwrap(), "--quiet"]);
    let e = run_err(&["bake", "roll", "--onto", mix.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(e.contains("has no node `sacrum`") && e.contains("bind"), "{e}");
}
