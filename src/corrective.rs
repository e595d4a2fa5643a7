//! Corrective shapes: volume-preserving morph targets for the smooth torso.
//!
//! The joints sit at the flexion axes, in the posterior part of the body (the paper's spine at the back of
//! every slice), so the torso's centroid lies in front of every bending axis. Bending forward therefore
//! shortens the front and the enclosed volume shrinks (−10.5 … −13.4 % with every joint at its flexion limit
//! under plain linear-blend skinning), bending backward stretches it (+5.0 … +6.3 %). Soft tissue is incompressible:
//! a real belly swells as the spine flexes. This module adds that swelling as two sparse morph targets per
//! joint, `flex_<J>` and `ext_<J>`, whose weights follow the joint's flexion:
//!
//! ```text
//! w_flex = max(0, f − rest) / (max − rest),   w_ext = max(0, rest − f) / (rest − min)      (both in [0, 1])
//! ```
//!
//! Shape: a radial swelling (or, for a negative scale, shrinking) of the horizontal bind-pose rings around
//! joint `J`'s seam, `δ_i = s · h_i · (p_i − c_i)` in the ring plane, with `c_i` the ring's centre and
//! `h_i` the seam's tent (1 on the seam ring, ½ at the vertebra centres, 0 at the next seams; the tents
//! of consecutive joints sum to 1) from the skin weights of the two nodes the joint separates. The scale `s` is fitted so that the shape cancels, to first order,
//! the volume change of that joint alone at its limit: `s = −ΔV_pose / ΔV_shape`. Volume changes at the
//! seams add up nearly linearly, so the combined poses stay within about ±1 % (tested: ±5 % at every
//! extreme pose is the requirement). Axial and lateral bending change the volume by about 1 % and are
//! not corrected. The slices skin needs none: each rigid ring keeps its own volume.

use glam::{DAffine3, DVec3, Quat, Vec3};

use crate::pose::Skeleton;
use crate::rig::{Angles, Rig};
use crate::torso::{self, TorsoMesh};

/// One sparse morph target in bind space: `positions[indices[k]] += weight · offsets[k]` (metres).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Morph {
    /// Target name, `flex_<joint>` or `ext_<joint>`.
    pub name: String,
    /// Vertex indices, increasing, at least one.
    pub indices: Vec<u32>,
    /// Offsets of those vertices at weight 1, metres.
    pub offsets: Vec<Vec3>,
}

/// Displacement magnitude of the unit shape, metres (small, so the fit stays linear).
const UNIT: f32 = 0.01;

/// Builds the corrective morphs of a smooth torso: two per rig joint, in rig order `[flex_J0, ext_J0,
/// flex_J1, …]`, matching [`weights`]. The mesh must be bound in the rig's rest pose on `skel`.
///
/// Cost: only the triangles near joint `J`'s seam are evaluated. With `J` alone bent, every vertex bound
/// wholly above it turns rigidly about `J`'s node and every vertex wholly below it stays, and a tetrahedron
/// `det(a − o, b − o, c − o)` with its apex `o` on the rotation's centre keeps its volume under that
/// rotation; so with `o` at `J`'s node the volume changes only in the triangles that touch a vertex
/// blended across `J` or one the shape moves.
pub fn build(rig: &Rig, skel: &Skeleton, mesh: &TorsoMesh) -> Vec<Morph> {
    let nv = mesh.positions.len();
    let bind = skel.pose_world(&rig.rest_pose());
    let bind_inv: Vec<DAffine3> = bind.iter().map(|b| b.inverse()).collect();
    let rest = rig.rest_pose();
    let v0 = torso::volume(&mesh.positions, &mesh.indices);
    let centre = ring_centres(&mesh.positions);
    let mut tris_of: Vec<Vec<u32>> = vec![Vec::new(); nv];
    for (t, tri) in mesh.indices.chunks_exact(3).enumerate() {
        for &i in tri {
            tris_of[i as usize].push(t as u32);
        }
    }
    let mut out = Vec::with_capacity(2 * rig.len());
    for (j, joint) in rig.joints.iter().enumerate() {
        let upper = skel.node_of_joint(j) as u16;
        let lower = skel.parents[upper as usize].expect("joint nodes have parents") as u16;
        let weight_of = |i: usize, node: u16| -> f32 { (0..4).filter(|&k| mesh.joints[i][k] == node).map(|k| mesh.weights[i][k]).sum() };
        // Nodes at and above `upper` (parents come before children) turn with the joint.
        let moved = |node: u16| node >= upper;
        let mut indices = Vec::new();
        let mut unit = Vec::new();
        let mut local = Vec::new(); // triangles whose volume can change
        for i in 0..nv {
            let h = seam_tent(weight_of(i, upper), weight_of(i, lower));
            let d = mesh.positions[i] - centre[i];
            let radial = Vec3::new(d.x, 0.0, d.z) * (UNIT * h);
            let shaped = radial.length_squared() > 1e-14;
            if shaped {
                indices.push(i as u32);
                unit.push(radial);
            }
            let (js, ws) = (mesh.joints[i], mesh.weights[i]);
            let blended = (0..4).any(|k| ws[k] != 0.0 && moved(js[k])) && (0..4).any(|k| ws[k] != 0.0 && !moved(js[k]));
            if shaped || blended {
                local.extend_from_slice(&tris_of[i]);
            }
        }
        local.sort_unstable();
        local.dedup();
        if indices.is_empty() {
            // No seam vertices (a degenerate mesh): keep the layout with one zero offset.
            indices.push(0);
            unit.push(Vec3::ZERO);
        }
        let mut offset = vec![Vec3::ZERO; nv];
        for (&i, u) in indices.iter().zip(&unit) {
            offset[i as usize] = *u;
        }
        let o = bind[upper as usize].translation;
        for (prefix, limit) in [("flex", joint.limits.flexion[1]), ("ext", joint.limits.flexion[0])] {
            let mut pose = rest.clone();
            pose[j].flexion = limit;
            let world = skel.pose_world(&pose);
            let skinning: Vec<DAffine3> = world.iter().zip(&bind_inv).map(|(w, b)| *w * *b).collect();
            // Skinning is linear in the bind position, so the shape's offset is skinned like a point's.
            let skin_at = |i: usize, with_shape: bool| -> DVec3 {
                let p = (mesh.positions[i] + if with_shape { offset[i] } else { Vec3::ZERO }).as_dvec3();
                let (js, ws) = (mesh.joints[i], mesh.weights[i]);
                (0..4).filter(|&k| ws[k] != 0.0).map(|k| f64::from(ws[k]) * skinning[js[k] as usize].transform_point3(p)).sum::<DVec3>() - o
            };
            let det = |t: u32, f: &dyn Fn(usize) -> DVec3| -> f64 {
                let tri = &mesh.indices[3 * t as usize..3 * t as usize + 3];
                let [a, b, c] = [tri[0], tri[1], tri[2]].map(|i| f(i as usize));
                a.dot(b.cross(c))
            };
            let at_rest = |i: usize| mesh.positions[i].as_dvec3() - o;
            let (mut d_bent, mut d_shape) = (0.0, 0.0);
            for &t in &local {
                let bent = det(t, &|i| skin_at(i, false));
                d_bent += bent - det(t, &at_rest);
                d_shape += det(t, &|i| skin_at(i, true)) - bent;
            }
            let (d_bent, d_shape) = (d_bent / 6.0, d_shape / 6.0);
            let s = if d_shape.abs() > 1e-12 * v0.abs().max(1e-9) { (-d_bent / d_shape) as f32 } else { 0.0 };
            out.push(Morph { name: format!("{prefix}_{}", joint.name), indices: indices.clone(), offsets: unit.iter().map(|u| *u * s).collect() });
        }
    }
    out
}

/// The morph weights of a pose (degrees, rig order): two per joint, `[w_flex, w_ext]`, each in `[0, 1]`
/// (see the module documentation).
pub fn weights(rig: &Rig, angles: &[Angles]) -> Vec<f32> {
    weights_of_flexion(rig, angles.iter().map(|a| a.flexion))
}

/// The morph weights of one key of local joint rotations (rig order). Only the flexion of the
/// YXZ split is needed: for `q = qy·qx·qz`, `sin(flexion) = 2(w·x − y·z)`.
pub fn weights_of_rotations(rig: &Rig, rotations: &[Quat]) -> Vec<f32> {
    weights_of_flexion(rig, rotations.iter().map(|q| flexion_of(*q)))
}

/// The flexion angle (degrees) of a unit joint rotation `q = qy(axial)·qx(flexion)·qz(lateral)`, in f32
/// (exact enough for weights written as f32, and cheap on long clips).
pub fn flexion_of(q: Quat) -> f64 {
    (2.0 * (q.w * q.x - q.y * q.z)).clamp(-1.0, 1.0).asin().to_degrees() as f64
}

fn weights_of_flexion(rig: &Rig, flexion: impl Iterator<Item = f64>) -> Vec<f32> {
    let mut out = Vec::with_capacity(2 * rig.len());
    for (j, f) in rig.joints.iter().zip(flexion) {
        let [lo, hi] = j.limits.flexion;
        let d = f - j.rest.flexion;
        let flex = if d > 0.0 && hi > j.rest.flexion { (d / (hi - j.rest.flexion)).min(1.0) } else { 0.0 };
        let ext = if d < 0.0 && j.rest.flexion > lo { (-d / (j.rest.flexion - lo)).min(1.0) } else { 0.0 };
        out.push(flex as f32);
        out.push(ext as f32);
    }
    out
}

/// The tent of a joint's seam from the skin weights `wu`, `wl` of the two nodes it separates: 1 on the
/// seam ring, ½ at the two vertebra centres, 0 at the neighbouring seams. Along the spine the tents of
/// consecutive joints add up to 1 (a partition of unity), so that equal corrections of neighbouring
/// joints swell the body evenly instead of in ribs.
fn seam_tent(wu: f32, wl: f32) -> f32 {
    match (wu > 0.0, wl > 0.0) {
        (true, true) => 1.5 - wu.max(wl),
        (true, false) => wu - 0.5,
        (false, true) => wl - 0.5,
        (false, false) => 0.0,
    }
    .clamp(0.0, 1.0)
}

/// Bind-space positions with the morphs applied at `weights`.
pub fn apply(positions: &[Vec3], morphs: &[Morph], weights: &[f32]) -> Vec<Vec3> {
    let mut p = positions.to_vec();
    for (m, &w) in morphs.iter().zip(weights) {
        if w != 0.0 {
            for (&i, o) in m.indices.iter().zip(&m.offsets) {
                p[i as usize] += *o * w;
            }
        }
    }
    p
}

/// The centre of each vertex's horizontal bind-pose ring (vertices grouped by height to 0.01 mm); pole
/// vertices are their own ring and so have no radial offset.
fn ring_centres(positions: &[Vec3]) -> Vec<Vec3> {
    let key = |p: &Vec3| (p.y as f64 * 1e5).round() as i64;
    let mut sums: std::collections::HashMap<i64, (Vec3, f32)> = std::collections::HashMap::new();
    for p in positions {
        let e = sums.entry(key(p)).or_insert((Vec3::ZERO, 0.0));
        e.0 += *p;
        e.1 += 1.0;
    }
    positions
        .iter()
        .map(|p| {
            let (s, c) = sums[&key(p)];
            s / c
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_rest_every_weight_is_zero() {
        for name in crate::rig::BUILTIN_RIGS {
            let rig = Rig::builtin(name).unwrap();
            assert!(weights(&rig, &rig.rest_pose()).iter().all(|&w| w == 0.0), "{name}");
        }
    }

    #[test]
    fn flexion_of_a_quaternion_matches_the_yxz_split() {
        for &(f, a, l) in &[(10.0, 20.0, -30.0), (-52.0, 58.0, -7.0), (85.0, -40.0, 60.0), (0.0, 170.0, 0.0), (-89.0, 5.0, 5.0)] {
            let q = crate::pose::joint_rotation(Angles::new(f, a, l)).as_quat();
            assert!((flexion_of(q) - f).abs() < 1e-3, "{f} {a} {l}: {}", flexion_of(q));
            assert!((flexion_of(-q) - f).abs() < 1e-3, "sign of q must not matter");
        }
    }

    #[test]
    fn weights_are_fractions_of_the_range_beyond_rest() {
        let rig = Rig::default_rig();
        let mut pose = rig.rest_pose();
        // Joint k half way from rest to its flexion limit, joint 3 at its own extension limit.
        let k = rig.len() - 2;
        let j = &rig.joints[k];
        pose[k].flexion = j.rest.flexion + 0.5 * (j.limits.flexion[1] - j.rest.flexion);
        pose[3].flexion = rig.joints[3].limits.flexion[0];
        let w = weights(&rig, &pose);
        assert!((w[2 * k] - 0.5).abs() < 1e-6 && w[2 * k + 1] == 0.0, "flex/ext of joint {k}: {} {}", w[2 * k], w[2 * k + 1]);
        assert!((w[7] - 1.0).abs() < 1e-6 && w[6] == 0.0, "flex/ext of joint 3: {} {}", w[6], w[7]);
        assert!(w.iter().all(|&x| (0.0..=1.0).contains(&x)));
    }
}
