//! The torso mesh and its skinning slices coverage, smooth-surface topology and
//! volume at the extreme poses, weights, and body dimensions per rig.

use std::collections::HashMap;

use glam::{DAffine3, Vec3};
use spinerig::pose::Skeleton;
use spinerig::rig::{Angles, BUILTIN_RIGS, Dof, Rig};
use spinerig::torso::{self, SkinMode, TorsoMesh, TorsoOptions};

/// The extreme poses: every joint at its min (or max) limit of one DOF, the others at rest, and every
/// joint at a corner of all three DOFs at once (8 sign combinations).
fn extreme_poses(rig: &Rig) -> Vec<(String, Vec<Angles>)> {
    let mut out = Vec::new();
    for d in Dof::ALL {
        for (side, name) in [(0, "min"), (1, "max")] {
            let pose = rig
                .joints
                .iter()
                .map(|j| {
                    let mut a = j.rest;
                    a[d] = j.limits.get(d)[side];
                    a
                })
                .collect();
            out.push((format!("{} {name}", d.name()), pose));
        }
    }
    for corner in 0..8usize {
        let pose = rig.joints.iter().map(|j| Angles::from_array(std::array::from_fn(|k| j.limits.get(Dof::ALL[k])[(corner >> k) & 1]))).collect();
        out.push((format!("all DOFs at corner {corner:03b} (flexion, axial, lateral bits)"), pose));
    }
    out
}

/// The 25-joint rig with the cervical spine (C0_C1 … L5_S1), from `rigs/cervical-25.json`.
fn cervical_rig() -> Rig {
    let rig = Rig::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rigs/cervical-25.json")).unwrap();
    assert_eq!(rig.joints.len(), 25);
    rig
}

fn all_rigs() -> Vec<Rig> {
    let mut rigs: Vec<Rig> = BUILTIN_RIGS.iter().map(|n| Rig::resolve(n).unwrap()).collect();
    rigs.push(cervical_rig());
    rigs
}

fn bind(rig: &Rig, skel: &Skeleton) -> Vec<DAffine3> {
    skel.pose_world(&rig.rest_pose())
}

/// Every undirected edge lies in exactly two triangles and every directed edge in exactly one (a closed,
/// consistently oriented 2-manifold); returns the number of edges.
fn assert_closed_manifold(mesh: &TorsoMesh, what: &str) -> usize {
    let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
    for t in mesh.indices.chunks_exact(3) {
        assert!(t[0] != t[1] && t[1] != t[2] && t[0] != t[2], "{what}: degenerate triangle {t:?}");
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            *directed.entry((a, b)).or_default() += 1;
        }
    }
    for (&(a, b), &c) in &directed {
        assert_eq!(c, 1, "{what}: directed edge {a}->{b} appears {c} times (inconsistent winding)");
        assert_eq!(directed.get(&(b, a)), Some(&1), "{what}: edge {a}-{b} is a boundary (mesh not watertight)");
    }
    directed.len() / 2
}

#[test]
fn smooth_surface_is_one_closed_manifold_wound_outward() {
    for rig in all_rigs() {
        let skel = Skeleton::from_rig(&rig);
        let mesh = TorsoMesh::build(&rig, &skel, SkinMode::Smooth);
        let what = format!("{} smooth", rig.name);
        let edges = assert_closed_manifold(&mesh, &what);
        // A closed surface of genus 0: V − E + F = 2.
        let euler = mesh.positions.len() as i64 - edges as i64 + mesh.triangle_count() as i64;
        assert_eq!(euler, 2, "{what}: Euler characteristic {euler}, expected 2 (one sphere-like surface)");
        let v = torso::volume(&mesh.positions, &mesh.indices);
        assert!(v > 0.01 && v < 0.2, "{what}: volume {v} m³ should be positive (CCW outward) and torso-sized");
        // Normals: unit, and on the outward side of every adjacent face.
        assert_eq!(mesh.normals.len(), mesh.positions.len());
        for (i, n) in mesh.normals.iter().enumerate() {
            assert!((n.length() - 1.0).abs() < 1e-5, "{what}: normal {i} has length {}", n.length());
        }
        let mut bad = 0;
        for t in mesh.indices.chunks_exact(3) {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| mesh.positions[i as usize]);
            let face = (b - a).cross(c - a);
            for &i in t {
                if face.dot(mesh.normals[i as usize]) < 0.0 {
                    bad += 1;
                }
            }
        }
        assert!(bad * 200 < mesh.indices.len(), "{what}: {bad} vertex normals point against their faces");
        assert!(mesh.positions.len() < 4000 && mesh.triangle_count() < 8000, "{what}: mesh too big");
    }
}

#[test]
fn weights_sum_to_one_with_at_most_four_influences_and_every_joint_moves_something() {
    for rig in all_rigs() {
        let skel = Skeleton::from_rig(&rig);
        for mode in [SkinMode::Smooth, SkinMode::Slices] {
            let mesh = TorsoMesh::build(&rig, &skel, mode);
            let what = format!("{} {mode:?}", rig.name);
            let nv = mesh.positions.len();
            assert!(nv > 0 && mesh.joints.len() == nv && mesh.weights.len() == nv && mesh.normals.len() == nv, "{what}: attribute counts");
            assert!(mesh.indices.iter().all(|&i| (i as usize) < nv), "{what}: index out of range");
            let mut moved = vec![false; skel.len()];
            for (i, (j, w)) in mesh.joints.iter().zip(&mesh.weights).enumerate() {
                let sum: f32 = w.iter().sum();
                assert!((sum - 1.0).abs() <= 1e-6, "{what}: vertex {i} weights {w:?} sum to {sum}");
                assert!(w.iter().all(|&x| (0.0..=1.0).contains(&x)), "{what}: vertex {i} weight out of [0, 1]: {w:?}");
                let used: Vec<u16> = (0..4).filter(|&k| w[k] > 0.0).map(|k| j[k]).collect();
                assert!(!used.is_empty() && used.len() <= 4, "{what}: vertex {i}");
                let mut dedup = used.clone();
                dedup.sort();
                dedup.dedup();
                assert_eq!(dedup.len(), used.len(), "{what}: vertex {i} lists a node twice: {j:?}");
                for &node in &used {
                    assert!((node as usize) < skel.head(), "{what}: vertex {i} bound to node {node} (head or beyond)");
                    moved[node as usize] = true;
                }
                if mode == SkinMode::Slices {
                    assert_eq!(w[0], 1.0, "{what}: slices are bound rigidly (weight 1), vertex {i} has {w:?}");
                }
            }
            for (node, &m) in moved.iter().enumerate().take(skel.head()) {
                assert!(m, "{what}: node {node} ({}) moves no vertex", skel.names[node]);
            }
        }
    }
}

#[test]
fn skinning_at_the_bind_pose_is_the_identity() {
    let rig = Rig::default_rig();
    let skel = Skeleton::from_rig(&rig);
    let b = bind(&rig, &skel);
    for mode in [SkinMode::Smooth, SkinMode::Slices] {
        let mesh = TorsoMesh::build(&rig, &skel, mode);
        let posed = torso::skin(&mesh, &b, &b);
        let worst = posed.iter().zip(&mesh.positions).map(|(a, b)| (*a - *b).length()).fold(0.0, f32::max);
        assert!(worst < 1e-6, "{mode:?}: skin(bind, bind) moved a vertex by {worst} m");
    }
}

#[test]
fn slices_overlap_hides_every_gap_at_the_extreme_poses() {
    for rig in all_rigs() {
        let skel = Skeleton::from_rig(&rig);
        let b = bind(&rig, &skel);
        let tubes = torso::tubes(&rig, &skel, &TorsoOptions::with_mode(SkinMode::Slices));
        // One slice per vertebra plus the pelvis (sacrum) and the top cap (top joint).
        assert_eq!(tubes.len(), rig.vertebrae.len() + 2, "{}", rig.name);
        let rest = torso::coverage(&tubes, &b, &b);
        assert!(rest.margin > 0.005, "{}: rest pose coverage {rest:?}", rig.name);
        for (pose_name, pose) in extreme_poses(&rig) {
            let c = torso::coverage(&tubes, &b, &skel.pose_world(&pose));
            assert!(c.margin > 0.002, "{} at {pose_name}: a slice end is uncovered: {c:?}", rig.name);
        }
    }
}

/// A deterministic pseudo-random pose within the limits (xorshift).
fn random_pose(rig: &Rig, seed: &mut u64) -> Vec<Angles> {
    let mut next = || {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    };
    rig.joints
        .iter()
        .map(|j| {
            Angles::from_array(std::array::from_fn(|k| {
                let [lo, hi] = j.limits.get(Dof::ALL[k]);
                lo + (hi - lo) * next()
            }))
        })
        .collect()
}

#[test]
fn slices_overlap_hides_every_gap_inside_the_range() {
    let mut seed = 0x5eed_1991_u64;
    for rig in all_rigs() {
        let skel = Skeleton::from_rig(&rig);
        let b = bind(&rig, &skel);
        let tubes = torso::tubes(&rig, &skel, &TorsoOptions::with_mode(SkinMode::Slices));
        for _ in 0..12 {
            let pose = random_pose(&rig, &mut seed);
            let c = torso::coverage(&tubes, &b, &skel.pose_world(&pose));
            assert!(c.margin > 0.002, "{} at {pose:?}: a slice end is uncovered: {c:?}", rig.name);
        }
    }
}

#[test]
fn slices_without_overlap_show_gaps() {
    // The criterion can fail: slices that merely touch (no overlap, no taper) leave their ends on the
    // neighbour's boundary at rest and open gaps when bent.
    let rig = Rig::default_rig();
    let skel = Skeleton::from_rig(&rig);
    let b = bind(&rig, &skel);
    let opts = TorsoOptions { mode: SkinMode::Slices, overlap: 0.0, taper: 1.0, ..TorsoOptions::default() };
    let tubes = torso::tubes(&rig, &skel, &opts);
    let rest = torso::coverage(&tubes, &b, &b);
    assert!(rest.margin <= 1e-9, "touching slices cannot be strictly covered at rest: {rest:?}");
    let worst = extreme_poses(&rig).iter().map(|(_, pose)| torso::coverage(&tubes, &b, &skel.pose_world(pose)).margin).fold(f64::INFINITY, f64::min);
    assert!(worst < -0.005, "touching slices should open a gap of millimetres when bent, worst margin {worst}");
}

/// First moment `∫ (z − z_axis) dA` (m³) of the horizontal section at each joint about its flexion axis,
/// from the smooth mesh's seam ring at the joint's height (rig order).
fn hinge_moments(rig: &Rig, skel: &Skeleton, b: &[DAffine3]) -> Vec<f64> {
    let tube = &torso::tubes(rig, skel, &TorsoOptions::default())[0];
    (0..rig.joints.len())
        .map(|j| {
            let axis = b[skel.node_of_joint(j)].translation;
            let ring = tube.rings.iter().find(|r| (r[0].y - axis.y).abs() < 1e-9).expect("a seam ring at every joint");
            let (mut area, mut mz) = (0.0, 0.0);
            for k in 0..ring.len() {
                let (p, q) = (ring[k], ring[(k + 1) % ring.len()]);
                let cross = p.x * q.z - q.x * p.z;
                area += cross / 2.0;
                mz += (p.z + q.z) * cross / 6.0;
            }
            (mz - axis.z * area) * area.signum()
        })
        .collect()
}

#[test]
fn smooth_volume_at_the_extreme_poses() {
    // Axial and lateral extremes keep the volume within ±5 % (first-order change zero by symmetry).
    // Flexion about the posterior flexion axes changes it by the hinge term of linear blend skinning,
    // ΔV ≈ −Σ_j Δθ_j · ∫(z − z_axis) dA, whatever the weights (the section's centroid lies in front of
    // the spine): the test checks that the change is that term (and not worse). The corrective shapes
    // that cancel it are tested below (`smooth_asset_with_correctives_keeps_its_volume_at_the_extreme_poses`).
    for rig in all_rigs() {
        let skel = Skeleton::from_rig(&rig);
        let b = bind(&rig, &skel);
        let mesh = TorsoMesh::build(&rig, &skel, SkinMode::Smooth);
        let v0 = torso::volume(&mesh.positions, &mesh.indices);
        let moments = hinge_moments(&rig, &skel, &b);
        for (pose_name, pose) in extreme_poses(&rig) {
            let v = torso::volume(&torso::skin(&mesh, &b, &skel.pose_world(&pose)), &mesh.indices);
            let change = v / v0 - 1.0;
            let hinge: f64 = -rig.joints.iter().zip(&pose).zip(&moments).map(|((j, a), m)| (a.flexion - j.rest.flexion).to_radians() * m).sum::<f64>() / v0;
            println!("{} {pose_name}: volume {:+.2} %, hinge term {:+.2} %", rig.name, 100.0 * change, 100.0 * hinge);
            assert!((change - hinge).abs() < 0.02, "{} at {pose_name}: volume changed {:+.2} %, hinge term {:+.2} %", rig.name, 100.0 * change, 100.0 * hinge);
            if !pose_name.contains("flexion") && !pose_name.contains("corner") {
                assert!(change.abs() < 0.05, "{} at {pose_name}: volume changed {:+.2} % (limit ±5 %)", rig.name, 100.0 * change);
            }
        }
    }
}

/// The smooth torso as assets carry it (`Asset::posed`: mesh + corrective morph targets whose weights
/// follow the pose) keeps its volume within ±5 % at every extreme pose, flexion and the corners included,
/// where plain skinning changes it by the hinge term above (up to 13 %).
#[test]
fn smooth_asset_with_correctives_keeps_its_volume_at_the_extreme_poses() {
    for rig in all_rigs() {
        let asset = spinerig::asset::Asset::posed(rig.clone(), &rig.rest_pose(), SkinMode::Smooth).unwrap();
        assert_eq!(asset.morphs.len(), 2 * rig.len() + 1, "{}: two corrective shapes per joint and the breathing shape", rig.name);
        let b = bind(&rig, &asset.skeleton);
        let v0 = torso::volume(&asset.torso.positions, &asset.torso.indices);
        let mut plain_worst: f64 = 0.0;
        let mut poses = extreme_poses(&rig);
        for t in [[-52.0, 58.0, -7.0], [18.0, 108.0, -68.0], [85.0, 0.0, 0.0]] {
            let b = spinerig::bend(&rig, &rig.rest_pose(), &spinerig::BendParams::new(rig.len(), spinerig::Angles::from_array(t))).unwrap();
            poses.push((format!("bend {t:?}"), b.joints));
        }
        for (pose_name, pose) in poses {
            let world = asset.skeleton.pose_world(&pose);
            let mut mesh = asset.torso.clone();
            mesh.positions = spinerig::corrective::apply(&asset.torso.positions, &asset.morphs, &asset.morph_weights(&pose));
            let change = torso::volume(&torso::skin(&mesh, &b, &world), &mesh.indices) / v0 - 1.0;
            let plain = torso::volume(&torso::skin(&asset.torso, &b, &world), &mesh.indices) / v0 - 1.0;
            plain_worst = plain_worst.max(plain.abs());
            assert!(
                change.abs() < 0.05,
                "{} at {pose_name}: volume changed {:+.2} % with correctives (plain {:+.2} %)",
                rig.name,
                100.0 * change,
                100.0 * plain
            );
        }
        assert!(
            plain_worst > 0.05,
            "{}: without correctives some extreme should exceed 5 % ({:.2} %), else this test proves nothing",
            rig.name,
            100.0 * plain_worst
        );
    }
    // The slices skin needs none: its assets carry no morphs.
    let rig = Rig::default_rig();
    assert!(spinerig::asset::Asset::posed(rig.clone(), &rig.rest_pose(), SkinMode::Slices).unwrap().morphs.is_empty());
}

fn extent(mesh: &TorsoMesh) -> Vec3 {
    let lo = mesh.positions.iter().copied().fold(Vec3::splat(f32::INFINITY), Vec3::min);
    let hi = mesh.positions.iter().copied().fold(Vec3::splat(f32::NEG_INFINITY), Vec3::max);
    hi - lo
}

#[test]
fn the_three_rigs_are_different_bodies() {
    let size = |name: &str| {
        let rig = Rig::resolve(name).unwrap();
        let skel = Skeleton::from_rig(&rig);
        extent(&TorsoMesh::build(&rig, &skel, SkinMode::Smooth))
    };
    let (f, a, m) = (size("female-5"), size("adult-average"), size("male-95"));
    for (axis, k) in [("breadth (x)", 0), ("height (y)", 1), ("depth (z)", 2)] {
        assert!(f[k] < a[k] && a[k] < m[k], "{axis}: female-5 {} < adult-average {} < male-95 {} expected", f[k], a[k], m[k]);
    }
    // Breadth is the shoulders' (biacromial) breadth, within the superellipse's exactness.
    let rig = Rig::resolve("male-95").unwrap();
    assert!((m.x as f64 - rig.anthropometry.shoulder_breadth).abs() < 0.01, "male-95 breadth {} vs shoulders {}", m.x, rig.anthropometry.shoulder_breadth);
}

#[test]
fn a_cervical_rig_gets_a_neck() {
    let rig = cervical_rig();
    let skel = Skeleton::from_rig(&rig);
    let tubes = torso::tubes(&rig, &skel, &TorsoOptions::with_mode(SkinMode::Slices));
    // tubes: pelvis, then vertebrae bottom to top (L5 … C1), then the top cap.
    let width = |t: &torso::Tube| {
        let r = &t.rings[t.rings.len() / 2];
        r.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max) - r.iter().map(|p| p.x).fold(f64::INFINITY, f64::min)
    };
    let c3 = &tubes[tubes.len() - 4]; // C3
    let t6 = &tubes[tubes.len() - 2 - 13]; // T6
    let sh = rig.anthropometry.shoulder_breadth;
    assert!(width(c3) < 0.4 * sh, "C3 slice breadth {} should be neck-sized (shoulders {sh})", width(c3));
    assert!(width(t6) > 0.7 * sh, "T6 slice breadth {} should be chest-sized", width(t6));
}

#[test]
fn small_and_odd_rigs_build_closed_meshes() {
    // Two and three joints (the fewest a rig may have), and a rig whose rest pose is at every upper limit.
    let base = Rig::default_rig();
    let mut rigs = Vec::new();
    for n in [2, 3] {
        let mut r = base.clone();
        r.joints = base.joints[base.joints.len() - n..].to_vec();
        r.vertebrae = base.vertebrae[base.vertebrae.len() - (n - 1)..].to_vec();
        r.validate("test").unwrap();
        rigs.push(r);
    }
    let mut curled = base.clone();
    for j in &mut curled.joints {
        j.rest = j.limits.max();
    }
    curled.validate("test").unwrap();
    rigs.push(curled);
    for rig in rigs {
        let skel = Skeleton::from_rig(&rig);
        let what = format!("{} joints, rest {:?}", rig.joints.len(), rig.joints[0].rest);
        let mesh = TorsoMesh::build(&rig, &skel, SkinMode::Smooth);
        assert_closed_manifold(&mesh, &what);
        assert!(torso::volume(&mesh.positions, &mesh.indices) > 0.0, "{what}");
        assert!(mesh.positions.iter().chain(&mesh.normals).all(|p| p.is_finite()), "{what}: non-finite vertex");
        let slices = TorsoMesh::build(&rig, &skel, SkinMode::Slices);
        assert!(slices.positions.iter().all(|p| p.is_finite()) && !slices.indices.is_empty(), "{what}");
    }
}

#[test]
fn slice_normals_point_outward() {
    let rig = Rig::default_rig();
    let skel = Skeleton::from_rig(&rig);
    for (k, tube) in torso::tubes(&rig, &skel, &TorsoOptions::with_mode(SkinMode::Slices)).iter().enumerate() {
        let mesh = TorsoMesh::from_tubes(std::slice::from_ref(tube));
        let offset = usize::from(tube.bottom_pole.is_some());
        for (r, ring) in tube.rings.iter().enumerate() {
            let centre = ring.iter().copied().sum::<glam::DVec3>() / ring.len() as f64;
            for (i, p) in ring.iter().enumerate() {
                let n = mesh.normals[offset + r * ring.len() + i].as_dvec3();
                let out = (*p - centre).with_y(0.0).normalize();
                assert!((n.length() - 1.0).abs() < 1e-5, "slice {k} ring {r} vertex {i}: normal not unit");
                assert!(n.dot(out) > 0.0, "slice {k} ring {r} vertex {i}: normal {n} points inward");
            }
        }
    }
}

#[test]
fn the_back_lies_back_depth_behind_the_vertebral_centres() {
    // Between T1 and L3 the section's back is `back_depth` behind the spinal line, the polyline through
    // the vertebral-body centres (Skeleton::vertebra_center): check every smooth ring there.
    for name in BUILTIN_RIGS {
        let rig = Rig::resolve(name).unwrap();
        let skel = Skeleton::from_rig(&rig);
        let b = bind(&rig, &skel);
        let centres: Vec<glam::DVec3> = (0..rig.vertebrae.len())
            .map(|v| {
                let (node, local) = skel.vertebra_center(&rig, v);
                b[node].transform_point3(local)
            })
            .collect();
        let l3 = rig.vertebrae.iter().position(|v| v.name == "L3").unwrap();
        let tube = &torso::tubes(&rig, &skel, &TorsoOptions::default())[0];
        let mut checked = 0;
        for ring in &tube.rings {
            let y = ring[0].y;
            // Centres are listed top to bottom: find the pair bracketing y, from T1 (index 0) to L3.
            let Some(v) = (0..l3).find(|&v| centres[v + 1].y <= y && y <= centres[v].y) else { continue };
            let t = (y - centres[v + 1].y) / (centres[v].y - centres[v + 1].y);
            let spine_z = centres[v + 1].z + t * (centres[v].z - centres[v + 1].z);
            let back = ring.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
            let want = spine_z - rig.anthropometry.back_depth;
            assert!((back - want).abs() < 1e-9, "{name}: ring at y {y:.4}: back at z {back:.5}, expected {want:.5}");
            // and the front lies ahead of the spine: the spine is at the posterior side.
            let front = ring.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
            assert!(front - spine_z > rig.anthropometry.back_depth, "{name}: ring at y {y:.4}: the spine is not posterior");
            checked += 1;
        }
        assert!(checked >= 30, "{name}: only {checked} rings checked");
    }
}

/// Smallest corner angle of a triangle, degrees.
fn min_angle(p: [Vec3; 3]) -> f32 {
    (0..3)
        .map(|k| {
            let (a, b, c) = (p[k], p[(k + 1) % 3], p[(k + 2) % 3]);
            (b - a).angle_between(c - a).to_degrees()
        })
        .fold(180.0, f32::min)
}

/// The figure's torso (`BodyKind::TorsoCut`): the figure cut at the neck, shoulders and hips, each cut capped: one closed,
/// outward-wound 2-manifold of genus 0 once UV-seam twins are welded, no corner sharper than 0.5° (no
/// degenerate triangle; the caps' triangulations keep their corners at 2.9° or more, near the figure's
/// own 2.3–3.7°), UVs kept, and skinned to the vertebral chain alone.
#[test]
fn the_torso_cut_from_the_figure_is_closed_capped_and_on_the_chain_alone() {
    use spinerig::asset::{Asset, BodyKind};
    for name in BUILTIN_RIGS {
        let rig = Rig::resolve(name).unwrap();
        let (_, figure) = Asset::body(&rig, SkinMode::Smooth, BodyKind::Figure).unwrap();
        let sharpest = figure.indices.chunks_exact(3).map(|t| min_angle([0, 1, 2].map(|k| figure.positions[t[k] as usize]))).fold(180.0, f32::min);
        for mode in [SkinMode::Smooth, SkinMode::Slices] {
            let what = format!("{name} {mode:?}");
            let (skel, mesh) = Asset::body(&rig, mode, BodyKind::TorsoCut).unwrap();
            assert_eq!(skel.len(), rig.len() + 2, "{what}: only sacrum, the joints and head");
            assert!(skel.extra_rotations.is_empty());
            for (js, ws) in mesh.joints.iter().zip(&mesh.weights) {
                for k in 0..4 {
                    assert!(ws[k] == 0.0 || (js[k] as usize) <= rig.len(), "{what}: weight on node {}", js[k]);
                }
            }
            assert_eq!(mesh.uvs.len(), mesh.positions.len(), "{what}: UVs kept");
            let mut ids: HashMap<[u32; 3], u32> = HashMap::new();
            let weld: Vec<u32> = mesh
                .positions
                .iter()
                .map(|p| {
                    let n = ids.len() as u32;
                    *ids.entry(p.to_array().map(f32::to_bits)).or_insert(n)
                })
                .collect();
            let welded = TorsoMesh { indices: mesh.indices.iter().map(|&i| weld[i as usize]).collect(), ..TorsoMesh::default() };
            let edges = assert_closed_manifold(&welded, &what);
            let euler = ids.len() as i64 - edges as i64 + mesh.triangle_count() as i64;
            assert_eq!(euler, 2, "{what}: Euler characteristic {euler}, expected 2 (one sphere-like surface)");
            let v = torso::volume(&mesh.positions, &mesh.indices);
            assert!(v > 0.02 && v < 0.12, "{what}: volume {v} m³ should be positive (wound outward) and torso-sized");
            let worst = mesh.indices.chunks_exact(3).map(|t| min_angle([0, 1, 2].map(|k| mesh.positions[t[k] as usize]))).fold(180.0, f32::min);
            println!(
                "{what}: {} vertices, {} triangles, {:.1} L, sharpest corner {worst:.2}° (figure {sharpest:.2}°)",
                mesh.positions.len(),
                mesh.triangle_count(),
                v * 1e3
            );
            assert!(worst >= sharpest.min(0.5), "{what}: a corner of {worst:.2}° (the figure's sharpest is {sharpest:.2}°): the cut left slivers");
        }
    }
}

/// The torso cut (`--body torso`) in either skin, with its corrective shapes at their weights, keeps
/// its closed volume within ±2 % of bind at the paper's Figure 1–6 targets on every built-in rig; and
/// each shape moves the two copies of a UV-seam point (twins at bit-identical bind positions) by the
/// same offset, bit for bit, so that no shape cracks the surface along the seams.
#[test]
fn the_torso_cut_with_its_morphs_keeps_its_volume_at_the_figures_in_either_skin() {
    use spinerig::asset::{Asset, BodyKind};
    use spinerig::corrective::{self, FIGURE_TARGETS};
    use spinerig::{BendParams, bend};
    let mut failures = Vec::new();
    for name in BUILTIN_RIGS {
        let rig = Rig::resolve(name).unwrap();
        for mode in [SkinMode::Smooth, SkinMode::Slices] {
            let what = format!("{name} {mode:?}");
            let asset = Asset::with_body(rig.clone(), &rig.rest_pose(), mode, BodyKind::TorsoCut).unwrap();
            let mesh = &asset.torso;
            assert!(asset.morphs.len() >= 2 * rig.len(), "{what}: the cut carries its correctives");
            // Twins: vertices sharing a bind position, bit for bit.
            let mut first: HashMap<[u32; 3], usize> = HashMap::new();
            let weld: Vec<usize> = mesh.positions.iter().enumerate().map(|(i, p)| *first.entry(p.to_array().map(f32::to_bits)).or_insert(i)).collect();
            let twins = weld.iter().enumerate().filter(|&(i, &w)| w != i).count();
            assert!(twins > 100, "{what}: only {twins} seam twins (the test proves nothing)");
            for m in &asset.morphs {
                let mut offset = vec![[0u32; 3]; mesh.positions.len()];
                for (&i, o) in m.indices.iter().zip(&m.offsets) {
                    offset[i as usize] = o.to_array().map(f32::to_bits);
                }
                let apart = (0..weld.len()).filter(|&i| offset[i] != offset[weld[i]]).count();
                if apart > 0 {
                    failures.push(format!("{what}: {} moves {apart} seam twins apart from their twin", m.name));
                }
            }
            let b = bind(&rig, &asset.skeleton);
            let v0 = torso::volume(&mesh.positions, &mesh.indices);
            for (k, t) in FIGURE_TARGETS.iter().enumerate() {
                let pose = bend(&rig, &rig.rest_pose(), &BendParams::new(rig.len(), Angles::from_array(*t))).unwrap().joints;
                let mut m = mesh.clone();
                m.positions = corrective::apply(&mesh.positions, &asset.morphs, &asset.morph_weights(&pose));
                let change = torso::volume(&torso::skin(&m, &b, &asset.skeleton.pose_world(&pose)), &m.indices) / v0 - 1.0;
                let plain = torso::volume(&torso::skin(mesh, &b, &asset.skeleton.pose_world(&pose)), &m.indices) / v0 - 1.0;
                println!("{what} Figure {}: volume {:+.2} % with its morphs (plain {:+.2} %)", k + 1, 100.0 * change, 100.0 * plain);
                if change.abs() > 0.02 {
                    failures.push(format!("{what} Figure {}: volume {:+.2} % of bind", k + 1, 100.0 * change));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
