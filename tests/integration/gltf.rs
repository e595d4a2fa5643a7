//! The glTF writer: re-parse what it writes with the `gltf` crate and check the documented layout (names,
//! hierarchy, skin, inverse binds, pose angles and sums, animations, extras), whole-or-nothing output,
//! streaming of long clips, and the `spinerig pose` command.

#![allow(clippy::needless_range_loop)]

use std::io::{self, Write};
use std::path::Path;

use glam::{DAffine3, DMat4, DQuat, DVec3, Quat, Vec3};
use spinerig::asset::{Animation, Asset};
use spinerig::export::gltf::{GENERATOR, TORSO_NODE, write_glb, write_glb_file, write_gltf, write_gltf_file};
use spinerig::pose::{Skeleton, joint_rotation, rotation_angles, sums};
use spinerig::torso::TorsoMesh;
use spinerig::{Angles, BendParams, Error, Rig, bend};

use crate::common::{run, run_err, run_ok};

const RIGS: [&str; 3] = ["adult-average", "male-95", "female-5"];
const FIGURE1: Angles = Angles::new(-52.0, 58.0, -7.0);

/// A small test torso independent of `torso.rs`: one 8-vertex ring around every skin joint (sacrum
/// and the joint nodes) in the rest pose, rigidly bound to it, consecutive rings joined by quads; the
/// vertices halfway up are blended 0.5 / 0.5 so the blending path is exercised too.
fn tube(rig: &Rig, skel: &Skeleton) -> TorsoMesh {
    let world = skel.pose_world(&rig.rest_pose());
    let seg = 8u32;
    let mut m = TorsoMesh::default();
    let rings = skel.joint_count + 1;
    for node in 0..rings {
        for s in 0..seg {
            let a = s as f64 / seg as f64 * std::f64::consts::TAU;
            let dir = DVec3::new(a.cos(), 0.0, a.sin());
            let p = world[node].transform_point3(dir * 0.08);
            let n = world[node].transform_vector3(dir).normalize();
            m.positions.push(p.as_vec3());
            m.normals.push(n.as_vec3());
            if s % 2 == 1 && node + 1 < rings {
                m.joints.push([node as u16, node as u16 + 1, 0, 0]);
                m.weights.push([0.5, 0.5, 0.0, 0.0]);
            } else {
                m.joints.push([node as u16, 0, 0, 0]);
                m.weights.push([1.0, 0.0, 0.0, 0.0]);
            }
        }
    }
    for r in 0..rings as u32 - 1 {
        for s in 0..seg {
            let (a, b) = (r * seg + s, r * seg + (s + 1) % seg);
            let (c, d) = (a + seg, b + seg);
            m.indices.extend_from_slice(&[a, c, b, b, c, d]);
        }
    }
    m
}

/// An asset of `rig` in `pose` with the test torso.
fn asset(rig: &str, pose: Option<Angles>) -> Asset {
    let rig = Rig::resolve(rig).unwrap();
    let angles = match pose {
        None => rig.rest_pose(),
        Some(t) => bend(&rig, &rig.rest_pose(), &BendParams::new(rig.joints.len(), t)).unwrap().joints,
    };
    let skeleton = Skeleton::from_rig(&rig);
    let torso = tube(&rig, &skeleton);
    Asset { rig, skeleton, torso, pose: angles, animations: vec![], morphs: vec![] }
}

fn glb(a: &Asset) -> Vec<u8> {
    let mut out = Vec::new();
    write_glb(&mut out, a).unwrap();
    out
}

fn extras(e: &gltf::json::Extras) -> serde_json::Value {
    serde_json::from_str(e.as_ref().expect("extras present").get()).unwrap()
}

fn affine(t: gltf::scene::Transform) -> DAffine3 {
    let m = DMat4::from_cols_array_2d(&t.matrix().map(|c| c.map(|x| x as f64)));
    DAffine3::from_mat4(m)
}

/// World transforms of every node of the default scene, by node index.
fn file_world(doc: &gltf::Document) -> Vec<DAffine3> {
    let mut world = vec![DAffine3::IDENTITY; doc.nodes().len()];
    fn walk(n: gltf::Node, parent: DAffine3, world: &mut [DAffine3]) {
        let w = parent * affine(n.transform());
        world[n.index()] = w;
        for c in n.children() {
            walk(c, w, world);
        }
    }
    for n in doc.default_scene().unwrap().nodes() {
        walk(n, DAffine3::IDENTITY, &mut world);
    }
    world
}

fn close(a: DAffine3, b: DAffine3, tol: f64) -> bool {
    DMat4::from(a).abs_diff_eq(DMat4::from(b), tol)
}

#[test]
fn static_pose_reparses_with_the_documented_layout() {
    for name in RIGS {
        let a = asset(name, Some(FIGURE1));
        let bytes = glb(&a);
        let (doc, buffers, _) = gltf::import_slice(&bytes).unwrap();
        let n = a.rig.joints.len();
        assert_eq!(doc.as_json().asset.generator.as_deref(), Some(GENERATOR));
        assert!(GENERATOR.starts_with("spinerig "));
        assert_eq!(doc.nodes().len(), n + 3, "{name}: sacrum, joints, head, torso");
        assert_eq!(doc.skins().len(), 1);
        assert_eq!(doc.meshes().len(), 1);
        // Names and parent chain: sacrum → L5_S1 → … → top joint → head.
        let nodes: Vec<_> = doc.nodes().collect();
        assert_eq!(nodes[0].name(), Some("sacrum"));
        for j in 0..n {
            let node = &nodes[a.skeleton.node_of_joint(j)];
            assert_eq!(node.name(), Some(a.rig.joints[j].name.as_str()));
        }
        assert_eq!(nodes[n + 1].name(), Some("head"));
        assert_eq!(extras(nodes[n + 1].extras())["site"], "head");
        for i in 0..=n {
            let kids: Vec<_> = nodes[i].children().map(|c| c.index()).collect();
            assert_eq!(kids, vec![i + 1], "{name}: node {i} has exactly the next node as child");
        }
        assert_eq!(nodes[n + 1].children().count(), 0);
        // Scene roots: sacrum and the torso node, which has no transform and carries the skin.
        let roots: Vec<_> = doc.default_scene().unwrap().nodes().map(|n| n.name().unwrap().to_string()).collect();
        assert_eq!(roots, vec!["sacrum".to_string(), TORSO_NODE.to_string()]);
        let torso = &nodes[n + 2];
        assert!(torso.mesh().is_some() && torso.skin().is_some());
        assert_eq!(affine(torso.transform()), DAffine3::IDENTITY);
        // Skin: sacrum + every joint node in skeleton order, skeleton = sacrum.
        let skin = doc.skins().next().unwrap();
        let joints: Vec<_> = skin.joints().map(|j| j.index()).collect();
        assert_eq!(joints, (0..=n).collect::<Vec<_>>());
        assert_eq!(skin.skeleton().unwrap().index(), 0);
        // Node TRS: translation = offsets, rotation = the pose, unit quaternions; decode back (YXZ).
        let locals = a.skeleton.local_rotations(&a.pose);
        let mut decoded = Vec::new();
        for i in 0..=n + 1 {
            let (t, r, s) = nodes[i].transform().decomposed();
            assert_eq!(s, [1.0; 3]);
            assert!(Vec3::from(t).abs_diff_eq(a.skeleton.offsets[i].as_vec3(), 1e-6));
            let q = Quat::from_array(r);
            assert!((q.length() - 1.0).abs() < 1e-6, "{name}: node {i} rotation is a unit quaternion");
            assert!(q.as_dquat().dot(locals[i]).abs() > 1.0 - 1e-6);
            if let Some(j) = a.skeleton.joint_of_node(i) {
                let back = rotation_angles(q.as_dquat());
                for (x, y) in back.to_array().iter().zip(a.pose[j].to_array()) {
                    assert!((x - y).abs() < 1e-3, "{name}: joint {j} decodes to {back:?}, pose {:?}", a.pose[j]);
                }
                decoded.push((j, back));
            }
        }
        decoded.sort_by_key(|d| d.0);
        let back: Vec<Angles> = decoded.into_iter().map(|d| d.1).collect();
        let (s, want) = (sums(&back), sums(&a.pose));
        for (x, y) in s.to_array().iter().zip(want.to_array()) {
            assert!((x - y).abs() < 0.01, "{name}: decoded sums {s:?} vs pose sums {want:?}");
        }
        for (x, y) in want.to_array().iter().zip(FIGURE1.to_array()) {
            assert!((x - y).abs() < 0.01, "{name}: Figure 1 is reachable");
        }
        // Extras: joints carry limits and rest (degrees), the scene the rig name and the pose's sums.
        for j in 0..n {
            let e = extras(nodes[a.skeleton.node_of_joint(j)].extras());
            let joint = &a.rig.joints[j];
            assert_eq!(e["limits"]["flexion"][0].as_f64(), Some(joint.limits.flexion[0]));
            assert_eq!(e["limits"]["lateral"][1].as_f64(), Some(joint.limits.lateral[1]));
            assert_eq!(e["rest"]["axial"].as_f64(), Some(joint.rest.axial));
            assert_eq!(e["rest"]["flexion"].as_f64(), Some(joint.rest.flexion));
        }
        let e = extras(doc.default_scene().unwrap().extras());
        assert_eq!(e["rig"], a.rig.name.as_str());
        assert!((e["sums"]["flexion"].as_f64().unwrap() - want.flexion).abs() < 1e-9);
        assert!((e["sums"]["axial"].as_f64().unwrap() - want.axial).abs() < 1e-9);
        // Mesh: the skinned attributes read back as written.
        let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
        let r = prim.reader(|b| Some(&buffers[b.index()]));
        let pos: Vec<[f32; 3]> = r.read_positions().unwrap().collect();
        assert_eq!(pos.len(), a.torso.positions.len());
        assert_eq!(pos[5], a.torso.positions[5].to_array());
        let jw: Vec<[u16; 4]> = r.read_joints(0).unwrap().into_u16().collect();
        assert_eq!(jw[1], a.torso.joints[1]);
        let ws: Vec<[f32; 4]> = r.read_weights(0).unwrap().into_f32().collect();
        assert!(ws.iter().all(|w| (w.iter().sum::<f32>() - 1.0).abs() < 1e-6));
        assert_eq!(r.read_indices().unwrap().into_u32().count(), a.torso.indices.len());
        assert_eq!(prim.bounding_box().min, {
            let mut lo = Vec3::splat(f32::INFINITY);
            a.torso.positions.iter().for_each(|p| lo = lo.min(*p));
            lo.to_array()
        });
        assert_eq!(bytes.len() % 4, 0, "a .glb is 4-byte aligned");
    }
}

#[test]
fn inverse_binds_times_bind_world_is_identity() {
    for name in RIGS {
        // The rest-pose file's own node transforms are the bind pose.
        let a = asset(name, None);
        let (doc, buffers, _) = gltf::import_slice(glb(&a)).unwrap();
        let world = file_world(&doc);
        let skin = doc.skins().next().unwrap();
        let ibms: Vec<_> = skin.reader(|b| Some(&buffers[b.index()])).read_inverse_bind_matrices().unwrap().collect();
        assert_eq!(ibms.len(), a.skeleton.joint_count + 1);
        for (k, joint) in skin.joints().enumerate() {
            let ibm = DAffine3::from_mat4(DMat4::from_cols_array_2d(&ibms[k].map(|c| c.map(|x| x as f64))));
            assert!(close(ibm * world[joint.index()], DAffine3::IDENTITY, 1e-5), "{name}: IBM[{k}] × world ≠ I");
        }
        // The posed file binds to the same rest pose: its IBMs equal the rest file's.
        let b = asset(name, Some(FIGURE1));
        let (doc2, buffers2, _) = gltf::import_slice(glb(&b)).unwrap();
        let ibms2: Vec<_> = doc2.skins().next().unwrap().reader(|x| Some(&buffers2[x.index()])).read_inverse_bind_matrices().unwrap().collect();
        assert_eq!(ibms, ibms2);
        // And the posed nodes' world transforms are the library's forward kinematics.
        let world2 = file_world(&doc2);
        let fk = b.skeleton.pose_world(&b.pose);
        for i in 0..fk.len() {
            assert!(close(world2[i], fk[i], 1e-5), "{name}: node {i} world transform");
        }
    }
}

/// An animation of `keys` keys sweeping flexion from rest to `t` (a bend per key from the previous).
fn sweep(a: &Asset, name: &str, keys: usize, fps: u32, t: Angles) -> Animation {
    let rig = &a.rig;
    let n = rig.joints.len();
    let mut cur = rig.rest_pose();
    let rest = rig.rest_sums();
    let (mut targets, mut rotations) = (Vec::new(), Vec::new());
    for k in 0..keys {
        let u = k as f64 / (keys - 1).max(1) as f64;
        let target =
            Angles::new(rest.flexion + u * (t.flexion - rest.flexion), rest.axial + u * (t.axial - rest.axial), rest.lateral + u * (t.lateral - rest.lateral));
        let r = bend(rig, &cur, &BendParams::new(n, target)).unwrap();
        cur = r.joints.clone();
        targets.push(r.sum);
        rotations.extend(cur.iter().map(|x| joint_rotation(*x).as_quat()));
    }
    Animation { name: name.into(), fps, targets, rotations, joints: n, breath: vec![] }
}

#[test]
fn animations_round_trip_with_sums_and_sign_continuity() {
    let mut a = asset("male-95", None);
    let mut anim = sweep(&a, "sweep", 12, 24, FIGURE1);
    // Flip the sign of one stored key: the writer must keep the written channel continuous.
    let n = a.rig.joints.len();
    anim.rotations[5 * n + 3] = -anim.rotations[5 * n + 3];
    let second = sweep(&a, "back", 4, 30, Angles::new(20.0, -10.0, 5.0));
    a.animations = vec![anim.clone(), second];
    let (doc, buffers, _) = gltf::import_slice(glb(&a)).unwrap();
    assert_eq!(doc.animations().len(), 2);
    let gl = doc.animations().next().unwrap();
    assert_eq!(gl.name(), Some("sweep"));
    assert_eq!(gl.channels().count(), n, "one rotation channel per joint node");
    let e = extras(gl.extras());
    assert_eq!(e["spinerig"]["fps"], 24);
    assert_eq!(e["spinerig"]["order"], "YXZ");
    let targets = e["spinerig"]["targets"].as_array().unwrap();
    assert_eq!(targets.len(), 12);
    // Decode every key: per node, then per rig joint.
    let mut keys = vec![vec![Angles::ZERO; n]; 12];
    let mut input = None;
    for ch in gl.channels() {
        assert_eq!(ch.target().property(), gltf::animation::Property::Rotation);
        assert_eq!(ch.sampler().interpolation(), gltf::animation::Interpolation::Linear);
        let node = ch.target().node().index();
        let j = a.skeleton.joint_of_node(node).expect("channels target joint nodes only");
        let input_index = ch.sampler().input().index();
        assert_eq!(*input.get_or_insert(input_index), input_index, "one shared time accessor");
        let r = ch.reader(|b| Some(&buffers[b.index()]));
        let times: Vec<f32> = r.read_inputs().unwrap().collect();
        assert_eq!(times.len(), 12);
        for (k, t) in times.iter().enumerate() {
            assert!((*t as f64 - k as f64 / 24.0).abs() < 1e-6);
        }
        let gltf::animation::util::ReadOutputs::Rotations(rot) = r.read_outputs().unwrap() else { panic!("rotation outputs") };
        let qs: Vec<Quat> = rot.into_f32().map(Quat::from_array).collect();
        for (k, q) in qs.iter().enumerate() {
            assert!((q.length() - 1.0).abs() < 1e-6);
            if k > 0 {
                assert!(q.dot(qs[k - 1]) >= 0.0, "joint {j}: key {k} flips sign");
            }
            keys[k][j] = rotation_angles(q.as_dquat());
        }
    }
    let times_acc = doc.accessors().nth(input.unwrap()).unwrap();
    assert_eq!(times_acc.min().unwrap()[0].as_f64(), Some(0.0));
    assert!((times_acc.max().unwrap()[0].as_f64().unwrap() - 11.0 / 24.0).abs() < 1e-6);
    for (k, key) in keys.iter().enumerate() {
        let s = sums(key);
        for d in 0..3 {
            let t = targets[k][d].as_f64().unwrap();
            assert!((t - anim.targets[k].to_array()[d]).abs() < 1e-9);
            assert!((s.to_array()[d] - t).abs() < 0.01, "key {k}: decoded sums {s:?} vs target {t}");
        }
    }
}

#[test]
fn gltf_and_bin_variant_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let mut a = asset("female-5", Some(FIGURE1));
    a.animations.push(sweep(&a, "sweep", 5, 30, FIGURE1));
    let path = dir.path().join("pose one.gltf");
    write_gltf_file(&path, &a).unwrap();
    assert!(dir.path().join("pose one.bin").exists());
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    assert_eq!(json["buffers"][0]["uri"], "pose%20one.bin");
    let (doc, buffers, _) = gltf::import(&path).unwrap();
    assert_eq!(doc.nodes().len(), a.rig.joints.len() + 3);
    assert_eq!(doc.animations().len(), 1);
    // Same document and bytes as the in-memory writer, apart from the buffer's uri and formatting.
    let (mut j, mut b) = (Vec::new(), Vec::new());
    write_gltf(&mut j, &mut b, "x.bin", &a).unwrap();
    assert_eq!(b, buffers[0].0);
    let g = gltf::Gltf::from_slice(&glb(&a)).unwrap();
    assert_eq!(g.blob.as_deref(), Some(&b[..]));
}

/// A writer that fails once `limit` bytes have gone through it.
struct FailAfter {
    limit: usize,
    seen: usize,
}

impl Write for FailAfter {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if self.seen + buf.len() > self.limit {
            return Err(io::Error::other("disk full (test)"));
        }
        self.seen += buf.len();
        Ok(buf.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

fn dir_names(dir: &Path) -> Vec<String> {
    let mut v: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn failed_writes_leave_no_partial_file_and_keep_existing_ones() {
    let a = asset("adult-average", Some(FIGURE1));
    let full = glb(&a).len();
    // A writer failing midway is an error, not a panic.
    let err = write_glb(FailAfter { limit: full / 2, seen: 0 }, &a).unwrap_err();
    assert!(matches!(err, Error::Io { .. }), "{err}");
    assert!(err.to_string().contains("disk full"));

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.glb");
    // New file: a fill that writes half a GLB then fails leaves nothing behind.
    let r = spinerig::io::write_atomic(&path, |w| {
        let bytes = glb(&a);
        w.write_all(&bytes[..bytes.len() / 2]).unwrap();
        Err(Error::invalid("test", "fill", "fails midway"))
    });
    assert!(r.is_err());
    assert!(dir_names(dir.path()).is_empty(), "left {:?}", dir_names(dir.path()));
    // Existing file: untouched by a failed write, replaced whole by a good one.
    std::fs::write(&path, b"old").unwrap();
    let r = spinerig::io::write_atomic(&path, |w| write_glb(FailAfter { limit: 100, seen: 0 }, &a).map(|_| w.flush().unwrap()));
    assert!(r.is_err());
    assert_eq!(std::fs::read(&path).unwrap(), b"old");
    assert_eq!(dir_names(dir.path()), vec!["t.glb"]);
    write_glb_file(&path, &a).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), glb(&a));
    // An inconsistent asset fails before anything is written: the .gltf and .bin stay as they were.
    let gpath = dir.path().join("u.gltf");
    std::fs::write(&gpath, b"old json").unwrap();
    std::fs::write(dir.path().join("u.bin"), b"old bin").unwrap();
    let mut bad = a.clone();
    bad.torso.indices.push(1_000_000);
    let err = write_gltf_file(&gpath, &bad).unwrap_err();
    assert!(err.to_string().contains("torso.indices"), "{err}");
    assert_eq!(std::fs::read(&gpath).unwrap(), b"old json");
    assert_eq!(std::fs::read(dir.path().join("u.bin")).unwrap(), b"old bin");
    assert_eq!(dir_names(dir.path()), vec!["t.glb", "u.bin", "u.gltf"]);
}

/// Counts bytes and keeps only the 12-byte header.
struct Counter {
    n: u64,
    head: Vec<u8>,
}

impl Write for Counter {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let want = 12usize.saturating_sub(self.head.len()).min(buf.len());
        self.head.extend_from_slice(&buf[..want]);
        self.n += buf.len() as u64;
        Ok(buf.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

#[test]
fn ten_minutes_at_60_fps_streams() {
    let mut a = asset("adult-average", None);
    let n = a.rig.joints.len();
    let frames = 10 * 60 * 60;
    let rest: Vec<Quat> = a.rig.rest_pose().iter().map(|x| joint_rotation(*x).as_quat()).collect();
    let mut rotations = Vec::with_capacity(frames * n);
    for k in 0..frames {
        let wobble = Quat::from_rotation_x((k as f32 * 0.01).sin() * 0.05);
        rotations.extend(rest.iter().map(|q| *q * wobble));
    }
    a.animations.push(Animation { name: "long".into(), fps: 60, targets: vec![a.rig.rest_sums(); frames], rotations, joints: n, breath: vec![] });
    let mut c = Counter { n: 0, head: Vec::new() };
    write_glb(&mut c, &a).unwrap();
    let total = u32::from_le_bytes(c.head[8..12].try_into().unwrap()) as u64;
    assert_eq!(c.n, total, "the header's length is what was written");
    assert!(total > (frames * n * 16) as u64, "every key of every joint is in the file");
}

#[test]
fn inconsistent_assets_are_errors_naming_the_field() {
    let a = asset("adult-average", None);
    let mut b = a.clone();
    b.pose.pop();
    assert!(write_glb(Vec::new(), &b).unwrap_err().to_string().contains("pose"));
    let mut b = a.clone();
    b.torso.joints[0] = [99, 0, 0, 0];
    assert!(write_glb(Vec::new(), &b).unwrap_err().to_string().contains("torso.joints[0][0]"));
    let mut b = a.clone();
    b.animations.push(Animation { name: "empty".into(), fps: 30, targets: vec![], rotations: vec![], joints: b.rig.len(), breath: vec![] });
    assert!(write_glb(Vec::new(), &b).unwrap_err().to_string().contains("no keys"));
    let mut b = a.clone();
    b.animations.push(Animation {
        name: "short".into(),
        fps: 30,
        targets: vec![Angles::ZERO; 2],
        rotations: vec![DQuat::IDENTITY.as_quat(); 3],
        joints: b.rig.len(),
        breath: vec![],
    });
    assert!(write_glb(Vec::new(), &b).unwrap_err().to_string().contains("short"));
}

#[test]
fn pose_command_writes_every_output() {
    let dir = tempfile::tempdir().unwrap();
    let glb_path = dir.path().join("fig1.glb");
    let gltf_path = dir.path().join("fig1.gltf");
    let out =
        run_ok(&["pose", "--target", "-52,58,-7", "--rig", "male-95", "--skin", "slices", "-o", glb_path.to_str().unwrap(), "-o", gltf_path.to_str().unwrap()]);
    let lines: Vec<_> = out.lines().collect();
    assert_eq!(lines.len(), 3, "{out}");
    assert!(lines[0].contains("fig1.glb") && lines[0].contains("bytes"), "{out}");
    assert!(lines[2].contains("fig1.bin"), "{out}");
    let (doc, _, _) = gltf::import(&glb_path).unwrap();
    let e = extras(doc.default_scene().unwrap().extras());
    assert_eq!(e["rig"], "male-95");
    assert!((e["sums"]["flexion"].as_f64().unwrap() + 52.0).abs() < 0.01);
    assert!((e["sums"]["axial"].as_f64().unwrap() - 58.0).abs() < 0.01);
    assert!(gltf::import(&gltf_path).is_ok());
    // Rest pose by default; an unreachable target says so but still writes.
    let rest = dir.path().join("rest.glb");
    run_ok(&["pose", "-o", rest.to_str().unwrap()]);
    let (doc, _, _) = gltf::import(&rest).unwrap();
    let rig = Rig::default_rig();
    let e = extras(doc.default_scene().unwrap().extras());
    assert!((e["sums"]["flexion"].as_f64().unwrap() - rig.rest_sums().flexion).abs() < 1e-9);
    let far = dir.path().join("far.glb");
    let o = run(&["pose", "--target", "-400,0,0", "-o", far.to_str().unwrap()]);
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("flexion") && err.contains("not reached") && err.contains("capacity"), "{err}");
    assert!(far.exists());
}

#[test]
fn pose_command_errors_are_one_sentence() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("x.obj");
    let err = run_err(&["pose", "-o", bad.to_str().unwrap()]);
    assert!(err.contains(".glb"), "{err}");
    assert!(!bad.exists());
    let err = run_err(&["pose", "--target", "1,2", "-o", dir.path().join("a.glb").to_str().unwrap()]);
    assert!(err.contains("three"), "{err}");
    let err = run_err(&["pose", "--rig", "nobody", "-o", dir.path().join("a.glb").to_str().unwrap()]);
    assert!(err.contains("nobody"), "{err}");
    let err = run_err(&["pose", "-o", dir.path().join("missing/dir/a.glb").to_str().unwrap()]);
    assert!(err.contains("a.glb"), "{err}");
    assert!(dir_names(dir.path()).is_empty());
}

/// Writes the test-torso assets (every rig rest + Figure 1 with two clips, .glb and .gltf) and checks
/// they re-parse; with `SPINERIG_TEST_OUT` set (scripts/test.sh does) they are written there so the
/// Khronos validator checks the skinned and animated paths even without the real torso or clips.
#[test]
fn validator_samples() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = std::env::var_os("SPINERIG_TEST_OUT").map(std::path::PathBuf::from).unwrap_or_else(|| tmp.path().into());
    std::fs::create_dir_all(&dir).unwrap();
    for name in RIGS {
        let rest = asset(name, None);
        let mut fig = asset(name, Some(FIGURE1));
        fig.animations = vec![sweep(&fig, "sweep", 20, 30, FIGURE1), sweep(&fig, "twist", 7, 24, Angles::new(10.0, -40.0, 12.0))];
        for (a, stem) in [(&rest, "rest"), (&fig, "fig1_anim")] {
            let p = dir.join(format!("test_writer_{name}_{stem}.glb"));
            write_glb_file(&p, a).unwrap();
            assert!(gltf::import(&p).is_ok());
        }
        let p = dir.join(format!("test_writer_{name}_fig1_anim.gltf"));
        write_gltf_file(&p, &fig).unwrap();
        assert!(gltf::import(&p).is_ok());
    }
}

#[test]
fn skeleton_only_gltf_has_no_bin() {
    // No mesh and no clips: no buffer at all, so no .bin beside the .gltf; still a valid document.
    let mut a = asset("adult-average", None);
    a.torso = TorsoMesh::default();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bones.gltf");
    write_gltf_file(&path, &a).unwrap();
    assert_eq!(dir_names(dir.path()), vec!["bones.gltf"]);
    assert_eq!(spinerig::export::gltf::gltf_files(&path, &a).unwrap(), vec![path.clone()]);
    let (doc, buffers, _) = gltf::import(&path).unwrap();
    assert!(buffers.is_empty() && doc.skins().len() == 0 && doc.meshes().len() == 0);
    assert_eq!(doc.nodes().len(), a.rig.joints.len() + 2);
    let bytes = glb(&a);
    assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize, bytes.len());
    assert!(gltf::Gltf::from_slice(&bytes).unwrap().blob.is_none());
}

#[cfg(unix)]
#[test]
fn written_files_are_readable_by_others_under_the_usual_umask() {
    // write_atomic's temporary file must not keep tempfile's owner-only 0600 mode.
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let probe = dir.path().join("probe");
    std::fs::write(&probe, b"x").unwrap(); // created with 0666 & !umask, like any tool's output
    let want = std::fs::metadata(&probe).unwrap().permissions().mode() & 0o777;
    let path = dir.path().join("t.glb");
    write_glb_file(&path, &asset("adult-average", None)).unwrap();
    assert_eq!(std::fs::metadata(&path).unwrap().permissions().mode() & 0o777, want);
}

// ---- corrective morph targets (smooth skin) ----

/// The real smooth (or slices) torso of `rig` in the Figure 1 pose, with its corrective morphs and the
/// built-in clips `clips` baked at 30 fps.
fn real_asset(rig: &str, skin: spinerig::torso::SkinMode, clips: &[&str]) -> Asset {
    let rig = Rig::resolve(rig).unwrap();
    let pose = bend(&rig, &rig.rest_pose(), &BendParams::new(rig.joints.len(), FIGURE1)).unwrap().joints;
    let mut a = Asset::posed(rig, &pose, skin).unwrap();
    for c in clips {
        let clip = spinerig::clip::Clip::builtin(c).unwrap();
        a.animations.push(spinerig::clip::bake(&a.rig, &clip, 30, Default::default(), &mut |_, _| {}).unwrap());
    }
    a
}

/// The morph targets of the file's one primitive, decoded from their sparse storage by hand (the
/// layout the writer promises: no base bufferView, u16/u32 indices, VEC3 f32 values).
fn decode_sparse_morphs(doc: &gltf::Document, buffers: &[gltf::buffer::Data]) -> Vec<spinerig::corrective::Morph> {
    let mesh = doc.meshes().next().unwrap();
    let names = extras(mesh.extras())["targetNames"].as_array().unwrap().iter().map(|n| n.as_str().unwrap().to_string()).collect::<Vec<_>>();
    let prim = mesh.primitives().next().unwrap();
    let vertices = prim.get(&gltf::Semantic::Positions).unwrap().count();
    let bytes = |v: gltf::buffer::View| &buffers[v.buffer().index()][v.offset()..v.offset() + v.length()];
    prim.morph_targets()
        .zip(names)
        .map(|(t, name)| {
            let acc = t.positions().expect("every target has POSITION");
            assert!(acc.view().is_none(), "{name}: sparse accessor with implicit zeros (no base bufferView)");
            assert_eq!(acc.count(), vertices);
            assert_eq!((acc.data_type(), acc.dimensions()), (gltf::accessor::DataType::F32, gltf::accessor::Dimensions::Vec3));
            let sp = acc.sparse().expect("sparse");
            let c = sp.count();
            let ib = &bytes(sp.indices().view())[sp.indices().offset()..];
            let indices: Vec<u32> = match sp.indices().index_type() {
                gltf::accessor::sparse::IndexType::U16 => (0..c).map(|i| u16::from_le_bytes([ib[2 * i], ib[2 * i + 1]]) as u32).collect(),
                gltf::accessor::sparse::IndexType::U32 => (0..c).map(|i| u32::from_le_bytes(ib[4 * i..4 * i + 4].try_into().unwrap())).collect(),
                other => panic!("{name}: index type {other:?}"),
            };
            let vb = &bytes(sp.values().view())[sp.values().offset()..];
            let f = |i: usize| f32::from_le_bytes(vb[4 * i..4 * i + 4].try_into().unwrap());
            let offsets = (0..c).map(|i| Vec3::new(f(3 * i), f(3 * i + 1), f(3 * i + 2))).collect();
            spinerig::corrective::Morph { name, indices, offsets }
        })
        .collect()
}

#[test]
fn morph_targets_round_trip_sparse_with_names_weights_and_bounds() {
    let a = real_asset("male-95", spinerig::torso::SkinMode::Smooth, &["roll", "breathing"]);
    let n = a.rig.joints.len();
    assert_eq!(a.morphs.len(), 2 * n + 1);
    let (doc, buffers, _) = gltf::import_slice(glb(&a)).unwrap();
    let mesh = doc.meshes().next().unwrap();
    let prim = mesh.primitives().next().unwrap();
    assert_eq!(prim.morph_targets().count(), 2 * n + 1, "two targets per joint and the breathing shape");
    let names: Vec<String> = a.morphs.iter().map(|m| m.name.clone()).collect();
    assert_eq!(names[0], format!("flex_{}", a.rig.joints[0].name));
    assert_eq!(names[1], format!("ext_{}", a.rig.joints[0].name));
    assert_eq!(names[2 * n], "breath");
    assert_eq!(extras(mesh.extras())["targetNames"], serde_json::json!(names));
    // Static weights: the pose's.
    let w = a.morph_weights(&a.pose);
    assert!(w.iter().any(|&x| x > 0.1), "Figure 1 flexes some joints beyond rest");
    assert_eq!(mesh.weights(), Some(w.as_slice()));
    // The sparse data decode to the asset's morphs exactly.
    assert_eq!(decode_sparse_morphs(&doc, &buffers), a.morphs);
    // The dense reading (implicit zeros + sparse values) lies within the accessor's min/max, which
    // are attained (the spec's exact bounds).
    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    for ((t, (pos, _, _)), m) in prim.morph_targets().zip(reader.read_morph_targets()).zip(&a.morphs) {
        let dense: Vec<[f32; 3]> = pos.unwrap().collect();
        assert_eq!(dense.len(), a.torso.positions.len());
        let acc = t.positions().unwrap();
        let (lo, hi) = (acc.min().unwrap(), acc.max().unwrap());
        for d in 0..3 {
            let col = dense.iter().map(|p| p[d]);
            let (dl, dh) = (col.clone().fold(f32::INFINITY, f32::min), col.fold(f32::NEG_INFINITY, f32::max));
            assert_eq!((lo[d].as_f64().unwrap() as f32, hi[d].as_f64().unwrap() as f32), (dl, dh), "{}: axis {d}", m.name);
        }
        let applied = spinerig::corrective::apply(&vec![Vec3::ZERO; dense.len()], std::slice::from_ref(m), &[1.0]);
        assert!(dense.iter().zip(&applied).all(|(p, q)| Vec3::from_array(*p) == *q), "{}: dense = sparse offsets", m.name);
    }
    // flex_J and ext_J have the same vertices and share one run of indices.
    let t: Vec<_> = prim.morph_targets().map(|t| t.positions().unwrap().sparse().unwrap()).collect();
    assert_eq!((t[0].indices().view().index(), t[0].indices().offset()), (t[1].indices().view().index(), t[1].indices().offset()));
    // Animations: one extra LINEAR `weights` channel on the torso node, sharing the time input,
    // frames × targets floats, key-major, equal to the asset's weights at every key.
    let torso = doc.nodes().find(|nd| nd.name() == Some(TORSO_NODE)).unwrap().index();
    for (gl, anim) in doc.animations().zip(&a.animations) {
        assert_eq!(gl.channels().count(), n + 1);
        let (weights, rotations): (Vec<_>, Vec<_>) = gl.channels().partition(|c| c.target().property() == gltf::animation::Property::MorphTargetWeights);
        assert_eq!(weights.len(), 1, "{}: one weights channel", anim.name);
        let ch = &weights[0];
        assert_eq!(ch.target().node().index(), torso);
        assert_eq!(ch.sampler().interpolation(), gltf::animation::Interpolation::Linear);
        assert_eq!(ch.sampler().input().index(), rotations[0].sampler().input().index());
        assert_ne!(ch.sampler().index(), rotations[0].sampler().index(), "its own sampler");
        let r = ch.reader(|b| Some(&buffers[b.index()]));
        let gltf::animation::util::ReadOutputs::MorphTargetWeights(mw) = r.read_outputs().unwrap() else { panic!("weights outputs") };
        let mw: Vec<f32> = mw.into_f32().collect();
        let m = a.morphs.len();
        assert_eq!(mw.len(), anim.frames() * m);
        let mut moved = false;
        for k in 0..anim.frames() {
            let want = a.animation_morph_weights(anim, k);
            assert_eq!(&mw[k * m..(k + 1) * m], want.as_slice(), "{}: key {k}", anim.name);
            moved |= want.iter().any(|&x| x > 0.0);
        }
        assert!(moved, "{}: some key has a non-zero morph weight", anim.name);
    }
}

/// Skin-joint world transforms at key `k` of animation `gl` (or the static pose for `None`), from the
/// file's node translations/rotations and the animation's decoded rotation keys.
fn file_skin_world(doc: &gltf::Document, buffers: &[gltf::buffer::Data], gl: Option<&gltf::Animation>, k: usize) -> Vec<DAffine3> {
    let nodes: Vec<_> = doc.nodes().collect();
    let mut rot: Vec<DQuat> = nodes.iter().map(|nd| Quat::from_array(nd.transform().decomposed().1).as_dquat()).collect();
    if let Some(gl) = gl {
        for ch in gl.channels().filter(|c| c.target().property() == gltf::animation::Property::Rotation) {
            let r = ch.reader(|b| Some(&buffers[b.index()]));
            let gltf::animation::util::ReadOutputs::Rotations(q) = r.read_outputs().unwrap() else { panic!() };
            rot[ch.target().node().index()] = Quat::from_array(q.into_f32().nth(k).unwrap()).as_dquat();
        }
    }
    let mut parent = vec![None; nodes.len()];
    for nd in &nodes {
        for c in nd.children() {
            parent[c.index()] = Some(nd.index());
        }
    }
    let skin = doc.skins().next().unwrap();
    let mut world = vec![DAffine3::IDENTITY; nodes.len()];
    // Nodes are written parent before child.
    for (i, nd) in nodes.iter().enumerate() {
        let t = DVec3::from(Vec3::from_array(nd.transform().decomposed().0));
        let local = DAffine3::from_rotation_translation(rot[i], t);
        world[i] = parent[i].map_or(local, |p| world[p] * local);
    }
    skin.joints().map(|j| world[j.index()]).collect()
}

#[test]
fn decoded_file_keeps_the_volume_within_5_percent_through_the_roll_clip() {
    for rig in ["male-95", "female-5"] {
        let a = real_asset(rig, spinerig::torso::SkinMode::Smooth, &["roll"]);
        let (doc, buffers, _) = gltf::import_slice(glb(&a)).unwrap();
        let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
        let reader = prim.reader(|b| Some(&buffers[b.index()]));
        let mut mesh = TorsoMesh {
            positions: reader.read_positions().unwrap().map(Vec3::from_array).collect(),
            indices: reader.read_indices().unwrap().into_u32().collect(),
            joints: reader.read_joints(0).unwrap().into_u16().collect(),
            weights: reader.read_weights(0).unwrap().into_f32().collect(),
            ..Default::default()
        };
        mesh.normals = vec![Vec3::Y; mesh.positions.len()];
        let skin = doc.skins().next().unwrap();
        let sr = skin.reader(|b| Some(&buffers[b.index()]));
        let bind: Vec<DAffine3> = sr
            .read_inverse_bind_matrices()
            .unwrap()
            .map(|m| DAffine3::from_mat4(DMat4::from_cols_array_2d(&m.map(|c| c.map(|x| x as f64)))).inverse())
            .collect();
        let morphs = decode_sparse_morphs(&doc, &buffers);
        let v0 = spinerig::torso::volume(&mesh.positions, &mesh.indices);
        let gl = doc.animations().next().unwrap();
        let wch = gl.channels().find(|c| c.target().property() == gltf::animation::Property::MorphTargetWeights).unwrap();
        let gltf::animation::util::ReadOutputs::MorphTargetWeights(mw) = wch.reader(|b| Some(&buffers[b.index()])).read_outputs().unwrap() else { panic!() };
        let mw: Vec<f32> = mw.into_f32().collect();
        let frames = a.animations[0].frames();
        let (mut worst, mut worst_plain) = (0.0f64, 0.0f64);
        for k in (0..frames).step_by(5).chain([frames - 1]) {
            let pose = file_skin_world(&doc, &buffers, Some(&gl), k);
            let mut m = mesh.clone();
            m.positions = spinerig::corrective::apply(&mesh.positions, &morphs, &mw[k * morphs.len()..(k + 1) * morphs.len()]);
            worst = worst.max((spinerig::torso::volume(&spinerig::torso::skin(&m, &bind, &pose), &m.indices) / v0 - 1.0).abs());
            worst_plain = worst_plain.max((spinerig::torso::volume(&spinerig::torso::skin(&mesh, &bind, &pose), &mesh.indices) / v0 - 1.0).abs());
        }
        eprintln!("{rig} roll, decoded glTF: worst volume change {:.2} % with morphs, {:.2} % without", worst * 100.0, worst_plain * 100.0);
        assert!(worst_plain > 0.05, "{rig}: without morphs the roll should lose > 5 % (else this test proves nothing): {worst_plain}");
        assert!(worst < 0.05, "{rig}: volume changes {:.2} % with the file's morphs", worst * 100.0);
        // The static pose (Figure 1) with the mesh's own weights.
        let w = doc.meshes().next().unwrap().weights().unwrap().to_vec();
        let mut m = mesh.clone();
        m.positions = spinerig::corrective::apply(&mesh.positions, &morphs, &w);
        let dv = spinerig::torso::volume(&spinerig::torso::skin(&m, &bind, &file_skin_world(&doc, &buffers, None, 0)), &m.indices) / v0 - 1.0;
        assert!(dv.abs() < 0.05, "{rig}: Figure 1 volume changes {:.2} %", dv * 100.0);
    }
}

#[test]
fn slices_and_morphless_assets_have_no_targets_and_sparse_keeps_files_small() {
    let slices = real_asset("male-95", spinerig::torso::SkinMode::Slices, &["roll"]);
    assert!(slices.morphs.is_empty());
    for a in [&slices, &asset("male-95", Some(FIGURE1))] {
        let bytes = glb(a);
        let (doc, _, _) = gltf::import_slice(&bytes).unwrap();
        let mesh = doc.meshes().next().unwrap();
        assert_eq!(mesh.primitives().next().unwrap().morph_targets().count(), 0);
        assert!(mesh.weights().is_none() && mesh.extras().is_none());
        assert!(doc.animations().all(|g| g.channels().all(|c| c.target().property() == gltf::animation::Property::Rotation)));
        let text = String::from_utf8_lossy(&bytes);
        assert!(!text.contains("targetNames") && !text.contains("\"sparse\""));
    }
    // Size: the smooth Figure 1 pose with and without its morphs; the sparse targets must cost far less
    // than dense ones (2 × joints × vertices × 12 bytes).
    let a = real_asset("male-95", spinerig::torso::SkinMode::Smooth, &[]);
    let mut plain = a.clone();
    plain.morphs.clear();
    let (with, without) = (glb(&a).len(), glb(&plain).len());
    let dense = a.morphs.len() * a.torso.positions.len() * 12;
    eprintln!("male-95 Figure 1 .glb: {without} bytes without morphs, {with} with ({} morph bytes; dense targets would add {dense})", with - without);
    // Each joint's swelling reaches about 2.5 vertebrae either side of its seam (a third of the torso).
    assert!(with > without && with - without < dense / 2, "{with} vs {without}, dense {dense}");
}

#[test]
fn inconsistent_morphs_are_errors_naming_the_field() {
    let base = real_asset("female-5", spinerig::torso::SkinMode::Smooth, &[]);
    let nv = base.torso.positions.len() as u32;
    type Break = Box<dyn Fn(&mut Asset)>;
    let cases: Vec<(Break, &str)> = vec![
        (Box::new(move |a: &mut Asset| a.morphs[3].indices.push(nv)), "morphs[3]"),
        (Box::new(|a: &mut Asset| a.morphs[0].offsets[0].x = f32::NAN), "morphs[0]"),
        (
            Box::new(|a: &mut Asset| {
                a.morphs.remove(0);
            }),
            "morphs",
        ),
        (Box::new(|a: &mut Asset| a.morphs[2].indices.swap(0, 1)), "morphs[2]"),
    ];
    for (break_it, field) in cases {
        let mut a = base.clone();
        break_it(&mut a);
        if field == "morphs[3]" {
            let o = a.morphs[3].offsets[0];
            a.morphs[3].offsets.push(o);
        }
        let e = write_glb(&mut Vec::new(), &a).unwrap_err().to_string();
        assert!(e.contains(field), "{field}: {e}");
    }
}
