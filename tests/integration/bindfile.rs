//! `spinerig bind`: the vertebral chain put into a skinned character file, read back with the `gltf`
//! crate: every other bone and weight kept, the rest shape unchanged, the clips playable `--onto` it.

use std::collections::HashMap;
use std::path::Path;

use glam::{DAffine3, DMat4, DQuat, DVec3};

use crate::common::{run_err, run_ok};

/// A file as read: node names, parents, world rest transforms, and per skinned primitive each
/// vertex's influences by node name, and its rest-pose skinned position (world).
struct Read {
    names: Vec<String>,
    parents: Vec<Option<usize>>,
    world: Vec<DAffine3>,
    influences: Vec<Vec<HashMap<String, f64>>>,
    skinned: Vec<Vec<DVec3>>,
    json: serde_json::Value,
}

fn read(path: &Path) -> Read {
    let (doc, buffers, _) = gltf::import(path).expect("the output reads back as glTF");
    let n = doc.nodes().len();
    let mut names = vec![String::new(); n];
    let mut parents = vec![None; n];
    let mut local = vec![DAffine3::IDENTITY; n];
    for node in doc.nodes() {
        names[node.index()] = node.name().unwrap_or_default().to_string();
        let (t, r, s) = node.transform().decomposed();
        local[node.index()] =
            DAffine3::from_scale_rotation_translation(DVec3::from(s.map(f64::from)), DQuat::from_array(r.map(f64::from)), DVec3::from(t.map(f64::from)));
        for c in node.children() {
            parents[c.index()] = Some(node.index());
        }
    }
    let mut world = vec![None; n];
    fn get(i: usize, parents: &[Option<usize>], local: &[DAffine3], world: &mut Vec<Option<DAffine3>>) -> DAffine3 {
        if let Some(w) = world[i] {
            return w;
        }
        let w = match parents[i] {
            Some(p) => get(p, parents, local, world) * local[i],
            None => local[i],
        };
        world[i] = Some(w);
        w
    }
    let world: Vec<DAffine3> = (0..n).map(|i| get(i, &parents, &local, &mut world)).collect();
    let (mut influences, mut skinned) = (Vec::new(), Vec::new());
    for node in doc.nodes() {
        let (Some(mesh), Some(skin)) = (node.mesh(), node.skin()) else { continue };
        let joints: Vec<usize> = skin.joints().map(|j| j.index()).collect();
        let ibm: Vec<DMat4> = skin
            .reader(|b| Some(&buffers[b.index()]))
            .read_inverse_bind_matrices()
            .unwrap()
            .map(|m| DMat4::from_cols_array_2d(&m.map(|c| c.map(f64::from))))
            .collect();
        for p in mesh.primitives() {
            let r = p.reader(|b| Some(&buffers[b.index()]));
            let pos: Vec<DVec3> = r.read_positions().unwrap().map(|x| DVec3::from(x.map(f64::from))).collect();
            let mut inf = vec![HashMap::new(); pos.len()];
            let mut at = vec![DVec3::ZERO; pos.len()];
            let mut set = 0;
            while let (Some(j), Some(w)) = (r.read_joints(set), r.read_weights(set)) {
                for (v, (j, w)) in j.into_u16().zip(w.into_f32()).enumerate() {
                    for k in 0..4 {
                        if w[k] > 0.0 {
                            let s = j[k] as usize;
                            *inf[v].entry(names[joints[s]].clone()).or_insert(0.0) += f64::from(w[k]);
                            at[v] += (DMat4::from(world[joints[s]]) * ibm[s]).transform_point3(pos[v]) * f64::from(w[k]);
                        }
                    }
                }
                set += 1;
            }
            influences.push(inf);
            skinned.push(at);
        }
    }
    let bytes = std::fs::read(path).unwrap();
    let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let json = serde_json::from_slice(&bytes[20..20 + len]).unwrap();
    Read { names, parents, world, influences, skinned, json }
}

impl Read {
    fn node(&self, name: &str) -> usize {
        self.names.iter().position(|n| n == name).unwrap_or_else(|| panic!("no node {name}"))
    }
    fn parent(&self, name: &str) -> &str {
        &self.names[self.parents[self.node(name)].unwrap()]
    }
}

/// A .glb with its JSON chunk replaced by `json` (same binary chunk).
fn with_json(glb: &[u8], json: &serde_json::Value) -> Vec<u8> {
    let n = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    let bin = &glb[20 + n..];
    let mut j = serde_json::to_vec(json).unwrap();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    out.extend(((12 + 8 + j.len() + bin.len()) as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&j);
    out.extend(bin);
    out
}

fn json_of(glb: &[u8]) -> serde_json::Value {
    let n = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    serde_json::from_slice(&glb[20..20 + n]).unwrap()
}

/// Bakes the breathing clip onto the `preset` skeleton (`--skeleton`) as `first.glb` in `dir`: a skinned
/// character with a clip on its spine, neck and clavicles.
fn preset_character(dir: &Path, preset: &str) -> std::path::PathBuf {
    let first = dir.join("first.glb");
    run_ok(&["bake", "breathing", "--skeleton", preset, "-o", first.to_str().unwrap(), "--quiet"]);
    first
}

const SPINE: [&str; 4] = ["mixamorig:Hips", "mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2"];

#[test]
fn bind_replaces_the_spine_by_the_chain_keeping_every_other_bone_weight_and_the_rest_shape() {
    let dir = tempfile::tempdir().unwrap();
    // A skinned Mixamo-named character with a clip on its spine, neck and clavicles.
    let first = preset_character(dir.path(), "mixamo");
    let bound = dir.path().join("bound.glb");
    let text = run_ok(&["bind", first.to_str().unwrap(), "-o", bound.to_str().unwrap()]);
    assert!(text.contains("replaced mixamorig:Hips, mixamorig:Spine, mixamorig:Spine1, mixamorig:Spine2"), "{text}");
    let (a, b) = (read(&first), read(&bound));
    let rig = spinerig::Rig::default_rig();
    // The chain: sacrum → L5_S1 → … → C7_T1 → head, each joint with its limits and rest.
    let mut below = "sacrum".to_string();
    for j in rig.joints.iter().rev() {
        assert_eq!(b.parent(&j.name), below);
        assert!(b.json["nodes"][b.node(&j.name)]["extras"]["limits"].is_object(), "{} has no limits", j.name);
        below = j.name.clone();
    }
    assert_eq!(b.parent("head"), "C7_T1");
    assert_eq!(b.parent("mixamorig:Neck"), "C7_T1");
    assert!(b.parent("mixamorig:LeftShoulder").starts_with('T'), "{}", b.parent("mixamorig:LeftShoulder"));
    // The replaced bones are gone, every other node keeps its world rest transform.
    for s in SPINE {
        assert!(!b.names.iter().any(|n| n == s), "{s} still there");
    }
    for (i, name) in a.names.iter().enumerate() {
        if SPINE.contains(&name.as_str()) {
            continue;
        }
        let d = (b.world[b.node(name)].translation - a.world[i].translation).length();
        let q = |m: &DAffine3| m.to_scale_rotation_translation().1;
        let turn = q(&b.world[b.node(name)]).angle_between(q(&a.world[i])).to_degrees();
        assert!(d < 1e-5 && turn < 1e-3, "{name} moved {d} m, turned {turn}°");
    }
    // Weights: every non-spine influence exactly as it was; the spine share now on the chain.
    let chain: Vec<String> = std::iter::once("sacrum".to_string()).chain(rig.joints.iter().map(|j| j.name.clone())).collect();
    let mut changed = 0;
    for (pa, pb) in a.influences.iter().zip(&b.influences) {
        for (va, vb) in pa.iter().zip(pb) {
            let spine_a: f64 = va.iter().filter(|(k, _)| SPINE.contains(&k.as_str())).map(|x| x.1).sum();
            let chain_b: f64 = vb.iter().filter(|(k, _)| chain.contains(k)).map(|x| x.1).sum();
            assert!((spine_a - chain_b).abs() < 1e-5, "spine share {spine_a} became {chain_b}");
            for (k, w) in va.iter().filter(|(k, _)| !SPINE.contains(&k.as_str())) {
                assert_eq!(vb.get(k), Some(w), "weight on {k} changed");
            }
            changed += usize::from(spine_a > 0.0);
        }
    }
    assert!(changed > 100, "only {changed} vertices had spine weight");
    // The rest shape is the same (the chain's bind matrices keep it).
    for (pa, pb) in a.skinned.iter().zip(&b.skinned) {
        let worst = pa.iter().zip(pb).map(|(x, y)| (*x - *y).length()).fold(0.0, f64::max);
        assert!(worst < 1e-4, "rest shape moved {worst} m");
    }
    // The clip keeps the channels of the bones that stay (neck, clavicles), none on the chain.
    let anims = b.json["animations"].as_array().unwrap();
    assert_eq!(anims.len(), 1);
    let targets: Vec<&str> =
        anims[0]["channels"].as_array().unwrap().iter().map(|c| b.names[c["target"]["node"].as_u64().unwrap() as usize].as_str()).collect();
    assert!(targets.contains(&"mixamorig:Neck") && !targets.iter().any(|t| chain.iter().any(|c| c == t)), "{targets:?}");
    // Corrective morphs fitted to the mesh, named for the players.
    let names = b.json["meshes"][0]["extras"]["targetNames"].as_array().unwrap();
    assert_eq!(names.len(), 2 * rig.joints.len());
    // The clips play on it, their joint rotations summing to the recorded targets.
    let played = dir.path().join("played.glb");
    run_ok(&["bake", "roll", "--onto", bound.to_str().unwrap(), "-o", played.to_str().unwrap(), "--quiet"]);
    let doc = gltf::Gltf::open(&played).unwrap();
    let anim = doc.animations().find(|a| a.name() == Some("roll")).unwrap();
    assert!(anim.channels().any(|c| c.target().property() == gltf::animation::Property::MorphTargetWeights));
}

#[test]
fn onto_a_bound_character_writes_usda_and_fits_correctives_it_lacks() {
    let dir = tempfile::tempdir().unwrap();
    let first = preset_character(dir.path(), "mixamo");
    let bound = dir.path().join("bound.glb");
    run_ok(&["bind", first.to_str().unwrap(), "--correctives", "no", "-o", bound.to_str().unwrap(), "--quiet"]);
    let targets = |p: &Path| json_of(&std::fs::read(p).unwrap())["meshes"][0]["extras"]["targetNames"].as_array().map_or(0, Vec::len);
    assert_eq!(targets(&bound), 0);
    let rig = spinerig::Rig::default_rig();
    // --onto fits the correctives the file lacks (default), or leaves them out.
    let (glb, usda) = (dir.path().join("roll.glb"), dir.path().join("roll.usda"));
    run_ok(&["bake", "roll", "--onto", bound.to_str().unwrap(), "-o", glb.to_str().unwrap(), "-o", usda.to_str().unwrap(), "--quiet"]);
    assert_eq!(targets(&glb), 2 * rig.joints.len());
    let plain = dir.path().join("plain.glb");
    run_ok(&["bake", "roll", "--onto", bound.to_str().unwrap(), "--correctives", "no", "-o", plain.to_str().unwrap(), "--quiet"]);
    assert_eq!(targets(&plain), 0);
    // The .usda: the chain as the Skeleton, the character's mesh bound to it, the clip and its shapes.
    let text = std::fs::read_to_string(&usda).unwrap();
    assert!(text.contains("def SkelRoot") && text.contains("def Skeleton") && text.contains("\"sacrum/L5_S1\""), "no skeleton");
    assert!(text.contains("def SkelAnimation \"roll\"") && text.contains("spinerig:target.timeSamples"), "no animation");
    let n = read(&first).skinned.iter().map(Vec::len).sum::<usize>();
    let points = text.lines().find(|l| l.trim_start().starts_with("point3f[] points")).unwrap();
    assert_eq!(points.matches('(').count(), n, "every skinned vertex is a point");
    assert_eq!(text.matches("def BlendShape").count(), 2 * rig.joints.len());
    // A pose onto it: .usda too; other formats refused.
    let posed = dir.path().join("posed.usda");
    run_ok(&["pose", "--target", "30,0,0", "--onto", bound.to_str().unwrap(), "-o", posed.to_str().unwrap()]);
    assert!(std::fs::read_to_string(&posed).unwrap().contains("spinerig:target"));
    let e = run_err(&["bake", "roll", "--onto", bound.to_str().unwrap(), "-o", dir.path().join("x.gltf").to_str().unwrap()]);
    assert!(e.contains(".glb or .usda"), "{e}");
}

#[test]
fn a_vrm_humanoid_map_finds_the_chain_whatever_the_bone_names_and_survives() {
    let dir = tempfile::tempdir().unwrap();
    let first = preset_character(dir.path(), "vrm");
    let glb = std::fs::read(&first).unwrap();
    let mut json = json_of(&glb);
    let names: Vec<String> = json["nodes"].as_array().unwrap().iter().map(|x| x["name"].as_str().unwrap_or_default().to_string()).collect();
    let node = |b: &str| names.iter().position(|x| x == b).unwrap();
    let map: serde_json::Map<String, serde_json::Value> =
        ["hips", "spine", "chest", "upperChest", "neck"].iter().map(|b| (b.to_string(), serde_json::json!({"node": node(b)}))).collect();
    // Names nothing could guess; only the humanoid map tells the chain.
    for (i, x) in json["nodes"].as_array_mut().unwrap().iter_mut().enumerate() {
        x["name"] = serde_json::json!(format!("bone{i}"));
    }
    json["extensions"] = serde_json::json!({"VRMC_vrm": {"specVersion": "1.0", "humanoid": {"humanBones": map}}});
    json["extensionsUsed"] = serde_json::json!(["VRMC_vrm"]);
    let vrm = dir.path().join("avatar.vrm.glb");
    std::fs::write(&vrm, with_json(&glb, &json)).unwrap();
    let out = dir.path().join("out.glb");
    let out_vrm = dir.path().join("out.vrm");
    let text = run_ok(&["bind", vrm.to_str().unwrap(), "-o", out.to_str().unwrap(), "-o", out_vrm.to_str().unwrap(), "--correctives", "no"]);
    // A VRM binds back into a .vrm: the same binary glTF, its humanoid map kept.
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&out_vrm).unwrap());
    let played = dir.path().join("played.vrm");
    run_ok(&["bake", "roll", "--onto", out_vrm.to_str().unwrap(), "-o", played.to_str().unwrap(), "--quiet"]);
    assert!(json_of(&std::fs::read(&played).unwrap())["extensions"]["VRMC_vrm"]["humanoid"].is_object());
    // A character without the map cannot be called a VRM, and nothing is written.
    let not_vrm = dir.path().join("not.vrm");
    let err = run_err(&["bind", first.to_str().unwrap(), "-o", not_vrm.to_str().unwrap()]);
    assert!(err.contains("not.vrm") && err.contains("no VRM humanoid map") && err.contains("FILE.glb"), "{err}");
    assert!(!not_vrm.exists());
    // The same check for clips and poses onto a character, before any work.
    let plain = dir.path().join("plain.glb");
    run_ok(&["bind", first.to_str().unwrap(), "-o", plain.to_str().unwrap(), "--correctives", "no", "--quiet"]);
    for cmd in [&["bake", "roll"][..], &["pose", "--target", "30,0,0"][..]] {
        let e = run_err(&[cmd, &["--onto", plain.to_str().unwrap(), "-o", not_vrm.to_str().unwrap()]].concat());
        assert!(e.contains("not.vrm") && e.contains("no VRM humanoid map"), "{e}");
        assert!(!not_vrm.exists());
    }
    let read = spinerig::character::GltfFile::read(&vrm).unwrap();
    assert_eq!(read.vrm_map(), Some(spinerig::character::VrmMap::V1));
    assert_eq!((read.vrm_node("hips"), read.vrm_node("upperChest"), read.vrm_node("leftEye")), (Some(node("hips")), Some(node("upperChest")), None));
    assert_eq!(spinerig::character::GltfFile::read(&first).unwrap().vrm_map(), None);
    assert!(text.contains(&format!("replaced bone{}, bone{}", node("hips"), node("spine"))), "{text}");
    let back = json_of(&std::fs::read(&out).unwrap());
    // The map still names a hierarchy: hips on the sacrum, the spine bones on vertebrae going up.
    let bones = &back["extensions"]["VRMC_vrm"]["humanoid"]["humanBones"];
    let name = |b: &str| back["nodes"][bones[b]["node"].as_u64().unwrap() as usize]["name"].as_str().unwrap().to_string();
    assert_eq!(name("hips"), "sacrum");
    let rig = spinerig::Rig::default_rig();
    let index = |n: String| rig.joints.iter().position(|j| j.name == n).unwrap_or_else(|| panic!("{n} is not a joint"));
    assert!(index(name("spine")) > index(name("chest")) && index(name("chest")) > index(name("upperChest")));
    assert_eq!(name("neck"), format!("bone{}", node("neck")));
    assert_eq!(back["extensionsUsed"], json["extensionsUsed"]);
    assert!(back["meshes"][0]["extras"]["targetNames"].is_null(), "--correctives no adds none");
}

#[test]
fn bind_refuses_files_it_cannot_bind_saying_what_it_looked_for() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.glb");
    let o = out.to_str().unwrap();
    let not = dir.path().join("not.glb");
    std::fs::write(&not, b"hello").unwrap();
    let e = run_err(&["bind", not.to_str().unwrap(), "-o", o]);
    assert!(e.contains("not.glb") && e.contains("is not a glTF 2.0 file"), "{e}");
    // No recognisable spine: the bone names looked for and how to name the chain.
    let first = preset_character(dir.path(), "mixamo");
    let glb = std::fs::read(&first).unwrap();
    let mut json = json_of(&glb);
    for (i, x) in json["nodes"].as_array_mut().unwrap().iter_mut().enumerate() {
        x["name"] = serde_json::json!(format!("bone{i}"));
    }
    let anon = dir.path().join("anon.glb");
    std::fs::write(&anon, with_json(&glb, &json)).unwrap();
    let e = run_err(&["bind", anon.to_str().unwrap(), "-o", o]);
    assert!(e.contains("looked for") && e.contains("mixamorig:Hips") && e.contains("--spine HIPS,SPINE,...,NECK"), "{e}");
    let e = run_err(&["bind", anon.to_str().unwrap(), "--spine", "nope,neck", "-o", o]);
    assert!(e.contains("`nope`") && e.contains("--spine"), "{e}");
    // Named explicitly, the same file binds.
    let j = |name: &str| {
        let orig = json_of(&glb);
        format!("bone{}", orig["nodes"].as_array().unwrap().iter().position(|x| x["name"] == name).unwrap())
    };
    let spine = [j("mixamorig:Hips"), j("mixamorig:Neck")].join(",");
    run_ok(&["bind", anon.to_str().unwrap(), "--spine", &spine, "-o", o, "--correctives", "no"]);
    std::fs::remove_file(&out).unwrap();
    // Not skinned: no mesh node with a skin.
    let mut json = json_of(&glb);
    for x in json["nodes"].as_array_mut().unwrap() {
        x.as_object_mut().unwrap().remove("skin");
    }
    json.as_object_mut().unwrap().remove("skins");
    let bare = dir.path().join("bare.glb");
    std::fs::write(&bare, with_json(&glb, &json)).unwrap();
    let e = run_err(&["bind", bare.to_str().unwrap(), "-o", o]);
    assert!(e.contains("bare.glb") && e.contains("no skinned mesh"), "{e}");
    // Only .glb out; never over the input.
    let e = run_err(&["bind", first.to_str().unwrap(), "-o", dir.path().join("x.usda").to_str().unwrap()]);
    assert!(e.contains(".glb"), "{e}");
    let e = run_err(&["bind", first.to_str().unwrap(), "-o", first.to_str().unwrap()]);
    assert!(!e.contains("panicked"), "{e}");
    assert_eq!(std::fs::read(&first).unwrap(), glb, "the input is unchanged");
    assert!(!out.exists(), "nothing written on errors");
}

/// The naming conventions the request lists, found without `--spine`: the mixamo preset skeleton's chain
/// renamed as Unreal, Unity, Rigify, MakeHuman/MPFB's default rig and VRoid (without a humanoid map) name
/// it binds, replacing exactly the hips and spine bones and hanging the neck off `C7_T1`; renamed to
/// names of none of them, it is refused.
#[test]
fn bind_finds_the_chain_by_each_naming_convention() {
    let dir = tempfile::tempdir().unwrap();
    let first = preset_character(dir.path(), "mixamo");
    let glb = std::fs::read(&first).unwrap();
    let chain = ["mixamorig:Hips", "mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2", "mixamorig:Neck"];
    let conventions: [(&str, [&str; 5]); 6] = [
        ("unreal", ["pelvis", "spine_01", "spine_02", "spine_03", "neck_01"]),
        ("unity", ["Hips", "Spine", "Chest", "UpperChest", "Neck"]),
        ("rigify", ["DEF-spine", "DEF-spine.001", "DEF-spine.002", "DEF-spine.003", "DEF-spine.004"]),
        ("mpfb", ["root", "spine05", "spine04", "spine03", "neck01"]),
        ("vroid", ["J_Bip_C_Hips", "J_Bip_C_Spine", "J_Bip_C_Chest", "J_Bip_C_UpperChest", "J_Bip_C_Neck"]),
        ("none", ["Bip01 Pelvis", "Bip01 Spine", "Bip01 Spine1", "Bip01 Spine2", "Bip01 Neck"]),
    ];
    for (convention, names) in conventions {
        let mut json = json_of(&glb);
        for x in json["nodes"].as_array_mut().unwrap() {
            if let Some(k) = chain.iter().position(|c| x["name"] == *c) {
                x["name"] = serde_json::json!(names[k]);
            }
        }
        let file = dir.path().join(format!("{convention}.glb"));
        std::fs::write(&file, with_json(&glb, &json)).unwrap();
        let out = dir.path().join(format!("{convention}_bound.glb"));
        let args = ["bind", file.to_str().unwrap(), "-o", out.to_str().unwrap(), "--correctives", "no", "--quiet"];
        if convention == "none" {
            let e = run_err(&args);
            assert!(e.contains("looked for") && e.contains("--spine"), "{e}");
            let spine = names.join(",");
            run_ok(&["bind", file.to_str().unwrap(), "--spine", &spine, "-o", out.to_str().unwrap(), "--correctives", "no", "--quiet"]);
        } else {
            run_ok(&args);
        }
        let b = read(&out);
        let replaced = &b.json["scenes"][0]["extras"]["spinerig_bind"]["replaced"];
        assert_eq!(replaced, &serde_json::json!(names[..4]), "{convention}: replaced bones");
        assert_eq!(b.parent(names[4]), "C7_T1", "{convention}: the neck hangs off the top joint");
    }
}

/// `--onto` plays a rig's clips only on a chain bound with that rig: bound with a rig file whose `T5_T6`
/// bends one degree further, the default rig is refused naming the joint and the rig bind recorded, and
/// the same file plays. (The built-in rigs share their angles, so any of them plays on another's chain.)
#[test]
fn onto_refuses_a_chain_bound_with_another_rigs_angles_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut rig: serde_json::Value = serde_json::from_str(&run_ok(&["rig", "show", "--json"])).unwrap();
    rig["name"] = serde_json::json!("custom");
    let max = rig["joints"][5]["limits"]["flexion"][1].as_f64().unwrap();
    rig["joints"][5]["limits"]["flexion"][1] = serde_json::json!(max + 1.0);
    let rig_file = dir.path().join("custom.json");
    std::fs::write(&rig_file, rig.to_string()).unwrap();
    let first = preset_character(dir.path(), "mixamo");
    let bound = dir.path().join("bound.glb");
    run_ok(&["bind", first.to_str().unwrap(), "--rig", rig_file.to_str().unwrap(), "--correctives", "no", "-o", bound.to_str().unwrap(), "--quiet"]);
    let out = dir.path().join("played.glb");
    for cmd in [&["bake", "roll"][..], &["pose", "--target", "30,0,0"][..]] {
        let e = run_err(&[cmd, &["--onto", bound.to_str().unwrap(), "-o", out.to_str().unwrap()]].concat());
        assert!(e.contains("bound.glb") && e.contains("`T5_T6`") && e.contains("`custom`") && e.contains("--rig"), "{e}");
        assert!(!out.exists(), "nothing written on errors");
    }
    run_ok(&["bake", "roll", "--rig", rig_file.to_str().unwrap(), "--onto", bound.to_str().unwrap(), "-o", out.to_str().unwrap(), "--quiet"]);
    assert!(out.is_file());
}

/// The built-in MakeHuman figure before binding (its game-engine bones `pelvis`, `spine_01`…`spine_03`,
/// `neck`, limbs, with their CC0 weights) written as a user's glTF character.
fn figure_character(path: &Path) {
    use spinerig::retarget::{NodeTree, Trs};
    let rig = spinerig::Rig::default_rig();
    let fig = spinerig::body::Figure::build(&rig);
    let bones = &fig.character.bones;
    let rest = bones
        .iter()
        .map(|b| {
            let local = b.parent.map_or(b.rest, |p| bones[p].rest.inverse() * b.rest);
            let (scale, rotation, translation) = local.to_scale_rotation_translation();
            Trs { translation, rotation, scale }
        })
        .collect();
    let tree = NodeTree { names: bones.iter().map(|b| b.name.clone()).collect(), parents: bones.iter().map(|b| b.parent).collect(), rest };
    spinerig::character::GltfFile::from_tree(&tree, Some(("body", &fig.character.mesh)), "figure").write_glb(path).unwrap();
}

/// Per clip of `clips` at 30 fps: the most new folds and new self-intersecting triangle
/// pairs at any key, and the worst change of the whole mesh's volume and of the torso's (the triangles
/// weighted at least half to the chain, closed by fans), played on a bound file as its glTF plays, with
/// the corrective weights multiplied by `gain` (1 as written).
fn quality_over_clips(bound: &Path, clips: &[&'static str], correctives: bool, gain: f32) -> Vec<(&'static str, usize, usize, f64, f64)> {
    use spinerig::clip::{self, Clip, Length};
    use spinerig::meshcheck::{Baseline, Region};
    let rig = spinerig::Rig::default_rig();
    let doc = spinerig::character::GltfFile::read(bound).unwrap();
    let asset = spinerig::bind_gltf::asset_of(&doc, &rig, &rig.rest_pose(), Vec::new(), correctives).unwrap();
    let share = spinerig::bind_gltf::read_bound(&doc, &rig).unwrap().chain_share;
    let m = &asset.torso;
    let base = Baseline::new(&m.positions, &m.indices);
    let region = Region::new(&m.positions, &m.indices, &share.iter().map(|&s| s >= 0.5).collect::<Vec<_>>());
    let bind = asset.skeleton.pose_world(&rig.rest_pose());
    let torso0 = region.volume(&m.positions);
    clips
        .iter()
        .map(|&c| {
            let anim = clip::bake(&rig, &Clip::builtin(c).unwrap(), 30, Length::Cycles(1), &mut |_, _| {}).unwrap();
            let mut worst = (c, 0, 0, 0.0f64, 0.0f64);
            for k in 0..anim.frames() {
                let pose: Vec<spinerig::rig::Angles> = anim.frame(k).iter().map(|q| spinerig::pose::rotation_angles(q.as_dquat())).collect();
                let mut posed = m.clone();
                posed.positions =
                    spinerig::corrective::apply(&m.positions, &asset.morphs, &asset.morph_weights(&pose).iter().map(|w| w * gain).collect::<Vec<_>>());
                let p = spinerig::torso::skin(&posed, &bind, &asset.skeleton.pose_world(&pose));
                let q = base.check(&p);
                let torso = region.volume(&p) / torso0 - 1.0;
                worst.1 = worst.1.max(q.folds);
                worst.2 = worst.2.max(q.intersections);
                worst.3 = if q.volume_change.abs() > worst.3.abs() { q.volume_change } else { worst.3 };
                worst.4 = if torso.abs() > worst.4.abs() { torso } else { worst.4 };
            }
            println!(
                "{}: {c}: {} new folds, {} new intersections, volume {:+.2} %, torso {:+.2} %",
                bound.display(),
                worst.1,
                worst.2,
                100.0 * worst.3,
                100.0 * worst.4
            );
            worst
        })
        .collect()
}

#[test]
fn a_makehuman_figure_given_by_path_binds_and_plays_the_clips_without_new_folds_keeping_its_volume() {
    let dir = tempfile::tempdir().unwrap();
    let (file, bound) = (dir.path().join("makehuman.glb"), dir.path().join("bound.glb"));
    figure_character(&file);
    let text = run_ok(&["bind", file.to_str().unwrap(), "-o", bound.to_str().unwrap()]);
    assert!(text.contains("replaced pelvis, spine_01, spine_02, spine_03"), "{text}");
    // The skin beside the clavicles rides their vertebra, as on the built-in figure (without it the
    // armpits folded: 2 new folds and 14 intersecting pairs in the roll, 8 and 26 in the circle).
    for (c, folds, intersections, volume, torso) in quality_over_clips(&bound, &spinerig::clip::BUILTIN_CLIPS, true, 1.0) {
        assert_eq!(folds, 0, "{c}: {folds} new folds");
        assert_eq!(intersections, 0, "{c}: {intersections} new self-intersecting triangle pairs");
        assert!(volume.abs() <= 0.02, "{c}: whole volume {:+.2} %", 100.0 * volume);
        assert!(torso.abs() <= 0.02, "{c}: torso volume {:+.2} %", 100.0 * torso);
    }
}

/// The MakeHuman test characters that `scripts/make_characters.py` exports with Blender (their own
/// `mixamo` and `game_engine` rigs, and the mixamo one as a VRM 1.0 model), bound and played over the built-in clips: no new folds, no new
/// self-intersections, the whole mesh's and the torso's volume within ±2 %; without correctives, or
/// with them overdriven, the roll shows the defects (so the checks can fail). Needs the characters: `scripts/test.sh` runs it
/// with `SPINERIG_CHARACTERS=DIR` after making them (`cargo test --release -- --ignored test_characters`).
#[test]
#[ignore = "needs the Blender-exported test characters; scripts/test.sh runs it with SPINERIG_CHARACTERS"]
fn test_characters_bound_keep_volume_without_new_folds_or_intersections() {
    let chars = std::path::PathBuf::from(std::env::var("SPINERIG_CHARACTERS").expect("SPINERIG_CHARACTERS names the folder of scripts/make_characters.py"));
    let dir = tempfile::tempdir().unwrap();
    for (name, ext) in [("makehuman_mixamo", "glb"), ("makehuman_game_engine", "glb"), ("makehuman_vrm", "vrm")] {
        let file = chars.join(format!("{name}.{ext}"));
        assert!(file.is_file(), "{} is missing; run scripts/make_characters.py", file.display());
        bound_character_is_clean(&file, name, dir.path(), false);
    }
}

/// Binds `file` into `dir` and plays the built-in clips on it: no new folds, no new self-intersections,
/// the whole mesh's and the torso's volume within ±2 %; without correctives, or with them overdriven,
/// the roll shows the defects (so the checks can fail): a lost volume, and folds or crossings (or, with
/// `over_volume`, a volume off by more than 2 % instead: a smooth tube swells but does not fold).
fn bound_character_is_clean(file: &Path, name: &str, dir: &Path, over_volume: bool) {
    let (bound, plain) = (dir.join(format!("{name}_bound.glb")), dir.join(format!("{name}_plain.glb")));
    run_ok(&["bind", file.to_str().unwrap(), "-o", bound.to_str().unwrap(), "--quiet"]);
    for (c, folds, intersections, volume, torso) in quality_over_clips(&bound, &spinerig::clip::BUILTIN_CLIPS, true, 1.0) {
        assert_eq!(folds, 0, "{name} {c}: {folds} new folds");
        assert_eq!(intersections, 0, "{name} {c}: {intersections} new self-intersecting triangle pairs");
        assert!(volume.abs() <= 0.02, "{name} {c}: whole volume {:+.2} %", 100.0 * volume);
        assert!(torso.abs() <= 0.02, "{name} {c}: torso volume {:+.2} %", 100.0 * torso);
    }
    // The checks can fail: plain skinning loses the torso's volume, correctives driven at three
    // times their weights crumple it.
    run_ok(&["bind", file.to_str().unwrap(), "--correctives", "no", "-o", plain.to_str().unwrap(), "--quiet"]);
    let roll = |f: &Path, on: bool, gain: f32| quality_over_clips(f, &["roll"], on, gain)[0];
    let plain = roll(&plain, false, 1.0);
    assert!(plain.4 < -0.02, "{name}: plain skinning keeps the torso's volume in the roll ({plain:?}), so that check proves nothing");
    let over = roll(&bound, true, 3.0);
    let caught = over.1 > 0 || over.2 > 0 || (over_volume && over.4.abs() > 0.02);
    assert!(caught, "{name}: overdriven correctives neither fold nor intersect in the roll ({over:?}), so those checks prove nothing");
}

/// spinerig's own torso on the VRM-named preset skeleton (three spine bones `spine`, `chest`,
/// `upperChest` carrying it 6/7/4 joints each, as `bake --skeleton vrm` writes it) bound back onto the
/// chain: as clean over the clips as the MakeHuman characters (with the seams square to the chain its
/// belly folded in the roll: 62 new folds, 136 intersecting pairs). Its correctives overdriven threefold
/// swell the torso by 24 % in the roll rather than fold it.
#[test]
fn the_vrm_named_preset_skeleton_bound_back_plays_the_clips_without_new_folds() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("vrm_skeleton.glb");
    run_ok(&["bake", "breathing", "--skeleton", "vrm", "-o", file.to_str().unwrap(), "--quiet"]);
    bound_character_is_clean(&file, "vrm_skeleton", dir.path(), true);
}

/// Keys of one channel: (time in seconds, value).
type Keys<const N: usize> = Vec<(f32, [f32; N])>;

/// `glb` with an animation `walk` on node `hips` appended: translation keys at 0, 0.5 and 1 s (forward
/// and up and down), rotation keys at 0 and 1 s (a 30° turn about Y). Returns the file and the keys.
fn with_hips_walk(glb: &[u8], hips: usize) -> (Vec<u8>, Keys<3>, Keys<4>) {
    let n = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    let mut json = json_of(glb);
    let mut bin = glb[20 + n + 8..].to_vec();
    let rest = json["nodes"][hips]["translation"].as_array().map_or([0.0; 3], |t| [0, 1, 2].map(|k| t[k].as_f64().unwrap() as f32));
    let tra: Keys<3> = vec![(0.0, rest), (0.5, [rest[0], rest[1] + 0.04, rest[2] + 0.2]), (1.0, [rest[0], rest[1], rest[2] + 0.4])];
    let q = DQuat::from_rotation_y(30f64.to_radians()).as_quat().to_array();
    let rot: Keys<4> = vec![(0.0, [0.0, 0.0, 0.0, 1.0]), (1.0, q)];
    let mut push = |json: &mut serde_json::Value, floats: Vec<f32>, kind: &str, count: usize, bounds: bool| {
        let off = bin.len();
        bin.extend(floats.iter().flat_map(|x| x.to_le_bytes()));
        let views = json["bufferViews"].as_array_mut().unwrap();
        views.push(serde_json::json!({"buffer": 0, "byteOffset": off, "byteLength": floats.len() * 4}));
        let mut acc = serde_json::json!({"bufferView": views.len() - 1, "componentType": 5126, "count": count, "type": kind});
        if bounds {
            acc["min"] = serde_json::json!([floats[0]]);
            acc["max"] = serde_json::json!([floats[floats.len() - 1]]);
        }
        let accs = json["accessors"].as_array_mut().unwrap();
        accs.push(acc);
        accs.len() - 1
    };
    let ti = push(&mut json, tra.iter().map(|k| k.0).collect(), "SCALAR", 3, true);
    let to = push(&mut json, tra.iter().flat_map(|k| k.1).collect(), "VEC3", 3, false);
    let ri = push(&mut json, rot.iter().map(|k| k.0).collect(), "SCALAR", 2, true);
    let ro = push(&mut json, rot.iter().flat_map(|k| k.1).collect(), "VEC4", 2, false);
    json["buffers"][0]["byteLength"] = serde_json::json!(bin.len());
    json["animations"].as_array_mut().unwrap().push(serde_json::json!({"name": "walk",
        "samplers": [{"input": ti, "output": to, "interpolation": "LINEAR"}, {"input": ri, "output": ro, "interpolation": "LINEAR"}],
        "channels": [{"sampler": 0, "target": {"node": hips, "path": "translation"}}, {"sampler": 1, "target": {"node": hips, "path": "rotation"}}]}));
    // Rebuild the .glb around the longer BIN chunk.
    let mut j = serde_json::to_vec(&json).unwrap();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    out.extend(((12 + 8 + j.len() + 8 + bin.len()) as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&j);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(&bin);
    (out, tra, rot)
}

#[test]
fn bind_keeps_the_hips_root_motion_on_the_sacrum() {
    let dir = tempfile::tempdir().unwrap();
    let first = preset_character(dir.path(), "mixamo");
    let glb = std::fs::read(&first).unwrap();
    let hips = read(&first).node("mixamorig:Hips");
    let (walk, tra, rot) = with_hips_walk(&glb, hips);
    let (file, bound) = (dir.path().join("walk.glb"), dir.path().join("bound.glb"));
    std::fs::write(&file, walk).unwrap();
    let a = read(&file);
    run_ok(&["bind", file.to_str().unwrap(), "-o", bound.to_str().unwrap(), "--correctives", "no", "--quiet"]);
    let b = read(&bound);
    let sacrum = b.node("sacrum");
    assert_eq!(sacrum, hips, "the sacrum takes the hips' node");
    // The bound walk keys the sacrum so that it moves rigidly with the hips of the original.
    let (doc, buffers, _) = gltf::import(&bound).unwrap();
    let anim = doc.animations().find(|x| x.name() == Some("walk")).expect("the walk is kept");
    let (mut keys_t, mut keys_r) = (Vec::new(), Vec::new());
    for ch in anim.channels().filter(|c| c.target().node().index() == sacrum) {
        let r = ch.reader(|x| Some(&buffers[x.index()]));
        let times: Vec<f32> = r.read_inputs().unwrap().collect();
        match r.read_outputs().unwrap() {
            gltf::animation::util::ReadOutputs::Translations(t) => keys_t = times.into_iter().zip(t).collect(),
            gltf::animation::util::ReadOutputs::Rotations(q) => keys_r = times.into_iter().zip(q.into_f32()).collect(),
            _ => panic!("the sacrum takes only translation and rotation keys"),
        }
    }
    assert_eq!(keys_t.iter().map(|k| k.0).collect::<Vec<_>>(), vec![0.0, 0.5, 1.0], "translation keyed at every key of either channel");
    assert_eq!(keys_r.len(), 2);
    let e = a.world[hips].inverse() * b.world[sacrum];
    for (k, &(tau, t)) in tra.iter().enumerate() {
        let r0 = DQuat::from_array(rot[0].1.map(f64::from));
        let r1 = DQuat::from_array(rot[1].1.map(f64::from));
        let hips_at = DAffine3::from_rotation_translation(r0.slerp(r1, f64::from(tau)), DVec3::from(t.map(f64::from)));
        let want = hips_at * e;
        let got_r = DQuat::from_array(keys_r[0].1.map(f64::from)).slerp(DQuat::from_array(keys_r[1].1.map(f64::from)), f64::from(tau));
        let got = DAffine3::from_rotation_translation(got_r, DVec3::from(keys_t[k].1.map(f64::from)));
        let d = (got.translation - want.translation).length();
        let turn = got.to_scale_rotation_translation().1.angle_between(want.to_scale_rotation_translation().1).to_degrees();
        assert!(d < 1e-5 && turn < 1e-3, "at {tau} s the sacrum is {d} m and {turn}° off the hips' motion");
    }
    assert!(keys_t[2].1[2] - keys_t[0].1[2] > 0.3, "the sacrum walks forward");
}
