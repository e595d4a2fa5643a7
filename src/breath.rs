//! The breathing shape: one morph target, `breath`, that expands the rib cage and the abdomen of
//! whatever torso mesh an asset carries, sized so that at weight 1 (full inspiration, from the built
//! body at 0) the chest circumference grows by the chest expansion Debouche et al. (2016) measured in
//! young healthy adults: [`UPPER_EXPANSION`] at the upper chest, [`LOWER_EXPANSION`] at the xiphoid.
//! The breathing clip's keys animate its weight. Derivation and levels: docs/design/body.md ("Breathing").

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::corrective::Morph;
use crate::pose::Skeleton;
use crate::rig::Rig;
use crate::torso::TorsoMesh;

/// The morph target's name (glTF target name, USD BlendShape).
pub const NAME: &str = "breath";

/// Chest expansion at the upper level (circumference, full expiration to full inspiration), metres:
/// 5.4 cm, the mean Debouche et al. (2016) report for 53 healthy adults aged 18–39.
pub const UPPER_EXPANSION: f64 = 0.054;

/// Chest expansion at the lower level (the xiphoid), metres: 6.4 cm, same study.
pub const LOWER_EXPANSION: f64 = 0.064;

/// The abdomen's relative expansion at the omphalion as a share of the xiphoid's (an estimate: the
/// study measured the rib cage only).
const ABDOMEN_SHARE: f64 = 0.5;

/// How far the back moves out compared with the front (the spine and the back stay nearly still; the
/// sternum and the belly move forward).
const BACK_SHARE: f64 = 0.35;

/// Torso skin this close to skin that is not wholly torso (chain share below 0.9: the arms and the
/// skin they share) moves less, down to not at all where they touch (metres): the
/// armpit's fold must not close onto the arm.
const ARM_CLEARANCE: f64 = 0.05;

/// Height bins of the section centres, metres.
const BIN: f64 = 0.01;

/// Where the shape is measured and shaped, heights above the floor in the rest pose, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Levels {
    /// The upper chest: the rig's chest (bust point) height, about the 4th intercostal space.
    pub upper: f64,
    /// The xiphoid: level with the T9 vertebral body's centre (the xiphisternal joint lies at T9), or,
    /// for a rig without T9, 40 % of the way from the chest height down to the omphalion.
    pub lower: f64,
    /// The omphalion (the rig's waist height), where the abdomen's expansion is shaped.
    pub waist: f64,
}

impl Levels {
    /// The levels of `rig` on its skeleton `skel` at rest.
    pub fn of(rig: &Rig, skel: &Skeleton) -> Levels {
        let an = &rig.anthropometry;
        let world = skel.pose_world(&rig.rest_pose());
        let fallback = an.chest_height - 0.4 * (an.chest_height - an.waist_height);
        let t9 = rig.vertebrae.iter().position(|v| v.name == "T9").map(|v| {
            let (node, local) = skel.vertebra_center(rig, v);
            world[node].transform_point3(local).y
        });
        let lower = t9.filter(|&y| y < an.chest_height - 0.03 && y > an.waist_height + 0.03).unwrap_or(fallback);
        Levels { upper: an.chest_height, lower, waist: an.waist_height }
    }
}

/// Per vertex, its skin share on the vertebral chain (`sacrum` and the rig joints' nodes, indices
/// `0..=joint_count`): 1 for the torso, 0 for an arm, the head or a leg.
pub fn torso_share(skel: &Skeleton, mesh: &TorsoMesh) -> Vec<f64> {
    let n = skel.joint_count;
    mesh.joints.iter().zip(&mesh.weights).map(|(js, ws)| (0..4).filter(|&k| js[k] as usize <= n).map(|k| f64::from(ws[k])).sum()).collect()
}

/// The circumference (convex hull perimeter: a tape spans hollows) of the torso's horizontal section at
/// height `y`: the cut of every triangle whose three vertices are mostly torso skin (`share` ≥ 0.5), so
/// arms beside the chest are left out. `None` when the plane misses the torso.
pub fn circumference(positions: &[Vec3], indices: &[u32], share: &[f64], y: f64) -> Option<f64> {
    let mut pts = Vec::new();
    for t in indices.chunks_exact(3) {
        if t.iter().any(|&i| share[i as usize] < 0.5) {
            continue;
        }
        for e in 0..3 {
            let (a, b) = (positions[t[e] as usize].as_dvec3(), positions[t[(e + 1) % 3] as usize].as_dvec3());
            if (a.y > y) != (b.y > y) {
                let p = a + (b - a) * ((y - a.y) / (b.y - a.y));
                pts.push((p.x, p.z));
            }
        }
    }
    (pts.len() >= 3).then(|| crate::body::hull_perimeter(&mut pts))
}

/// The relative expansion of the section at height `y`: smoothstep between knots `(height, value)`
/// given top to bottom, 0 outside them.
fn profile(knots: &[(f64, f64)], y: f64) -> f64 {
    for w in knots.windows(2) {
        let ((y0, v0), (y1, v1)) = (w[0], w[1]);
        if y <= y0 && y >= y1 {
            let u = ((y0 - y) / (y0 - y1)).clamp(0.0, 1.0);
            return v0 + (v1 - v0) * u * u * (3.0 - 2.0 * u);
        }
    }
    0.0
}

/// Builds the breathing morph of a skinned mesh bound in `rig`'s rest pose on `skel`, or `None` when
/// the mesh has no torso at the two levels. Each torso vertex moves horizontally away from its
/// section's centre line by `e(y) · b · t`, `t` its chain share (smoothstepped from 0.3 to 0.9, so arms
/// stay) and faded out within [`ARM_CLEARANCE`] of arm skin, `b` from [`BACK_SHARE`] at the back to 1
/// at the front, `e(y)` a smooth profile through
/// 0 above the shoulders, the upper and lower levels, the omphalion ([`ABDOMEN_SHARE`] of the lower
/// level's) and 0 below; the two levels' amplitudes are fitted so that the circumferences there grow by
/// [`UPPER_EXPANSION`] and [`LOWER_EXPANSION`]. Every offset is a function of the vertex's position and
/// weights, so vertices split at UV seams move together.
pub fn build(rig: &Rig, skel: &Skeleton, mesh: &TorsoMesh) -> Option<Morph> {
    let lv = Levels::of(rig, skel);
    let share = torso_share(skel, mesh);
    let p = &mesh.positions;
    let c_up = circumference(p, &mesh.indices, &share, lv.upper)?;
    let c_lo = circumference(p, &mesh.indices, &share, lv.lower)?;
    let d = lv.upper - lv.lower;
    let top = lv.upper + 0.8 * d;
    let bottom = lv.waist.min(lv.lower - 0.25 * d) - 0.6 * d;
    let knots = |a_up: f64, a_lo: f64| {
        let mut k = vec![(top, 0.0), (lv.upper, a_up), (lv.lower, a_lo)];
        if lv.waist < lv.lower - 0.25 * d {
            k.push((lv.waist, ABDOMEN_SHARE * a_lo));
        }
        k.push((bottom, 0.0));
        k
    };
    let centres = centre_line(p, &share, bottom, top);
    let centre_at = |y: f64| {
        let f = ((y - bottom) / BIN).clamp(0.0, (centres.len() - 1) as f64);
        let i = (f.floor() as usize).min(centres.len().saturating_sub(2));
        let u = f - i as f64;
        centres[i] * (1.0 - u) + centres[(i + 1).min(centres.len() - 1)] * u
    };
    // Per vertex: its horizontal direction (scaled by the front/back share, its torso share and its
    // clearance from the arms).
    let arm: Vec<DVec3> =
        p.iter().zip(&share).filter(|(q, s)| **s < 0.9 && f64::from(q.y) > bottom && f64::from(q.y) < top).map(|(q, _)| q.as_dvec3()).collect();
    // The arm points in cubes a little larger than the clearance: a point farther than a cube from
    // `q` is outside the clearance, so the nearest one within the 27 cubes round `q` (if any is within
    // the clearance) is the nearest of all, and otherwise `u` is 1 either way.
    const CELL: f64 = 1.2 * ARM_CLEARANCE;
    let cell = |q: DVec3| (q / CELL).floor().as_i64vec3();
    let mut cubes: std::collections::HashMap<glam::I64Vec3, Vec<DVec3>> = std::collections::HashMap::new();
    for a in &arm {
        cubes.entry(cell(*a)).or_default().push(*a);
    }
    let clearance = |q: DVec3| {
        let c = cell(q);
        let mut d2 = f64::INFINITY;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(pts) = cubes.get(&(c + glam::I64Vec3::new(dx, dy, dz))) {
                        d2 = pts.iter().map(|a| a.distance_squared(q)).fold(d2, f64::min);
                    }
                }
            }
        }
        let u = (d2.sqrt() / ARM_CLEARANCE).min(1.0);
        u * u * (3.0 - 2.0 * u)
    };
    let dirs: Vec<DVec3> = p
        .par_iter()
        .zip(&share)
        .map(|(q, &s)| {
            let q = q.as_dvec3();
            if q.y <= bottom || q.y >= top {
                return DVec3::ZERO;
            }
            let c = centre_at(q.y);
            let r = DVec3::new(q.x - c.x, 0.0, q.z - c.y);
            let len = r.length();
            let front = if len > 1e-9 { r.z / len } else { 0.0 };
            let b = BACK_SHARE + (1.0 - BACK_SHARE) * (1.0 + front) / 2.0;
            let u = ((s - 0.3) / 0.6).clamp(0.0, 1.0);
            if u <= 0.0 {
                return DVec3::ZERO;
            }
            r * b * u * u * (3.0 - 2.0 * u) * clearance(q)
        })
        .collect();
    let offsets = |a_up: f64, a_lo: f64| -> Vec<DVec3> {
        let k = knots(a_up, a_lo);
        p.iter().zip(&dirs).map(|(q, dir)| *dir * profile(&k, f64::from(q.y))).collect()
    };
    let grown = |o: &[DVec3], y: f64| {
        let moved: Vec<Vec3> = p.iter().zip(o).map(|(q, d)| (q.as_dvec3() + *d).as_vec3()).collect();
        circumference(&moved, &mesh.indices, &share, y)
    };
    let (mut a_up, mut a_lo) = (UPPER_EXPANSION / c_up, LOWER_EXPANSION / c_lo);
    for _ in 0..6 {
        let o = offsets(a_up, a_lo);
        let (g_up, g_lo) = (grown(&o, lv.upper)? - c_up, grown(&o, lv.lower)? - c_lo);
        if g_up <= 1e-6 || g_lo <= 1e-6 {
            return None;
        }
        a_up *= UPPER_EXPANSION / g_up;
        a_lo *= LOWER_EXPANSION / g_lo;
    }
    let o = offsets(a_up, a_lo);
    let (indices, offsets): (Vec<u32>, Vec<Vec3>) =
        o.iter().enumerate().filter(|(_, d)| d.length_squared() > 1e-14).map(|(i, d)| (i as u32, d.as_vec3())).unzip();
    (!indices.is_empty()).then(|| Morph { name: NAME.into(), indices, offsets })
}

/// The torso's section centres `(x, z)` (as a `DVec3`'s x and y) in [`BIN`] steps from `bottom` to
/// `top`: the middle of the extents of the mostly-torso vertices in each bin, empty bins filled from
/// their neighbours, then averaged over 5 bins.
fn centre_line(p: &[Vec3], share: &[f64], bottom: f64, top: f64) -> Vec<glam::DVec2> {
    let n = (((top - bottom) / BIN).ceil() as usize).max(1) + 1;
    let mut ext = vec![[f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY]; n];
    for (q, &s) in p.iter().zip(share) {
        let q = q.as_dvec3();
        if s < 0.9 || q.y < bottom - BIN || q.y > top + BIN {
            continue;
        }
        let i = (((q.y - bottom) / BIN).round().max(0.0) as usize).min(n - 1);
        let e = &mut ext[i];
        e[0] = e[0].min(q.x);
        e[1] = e[1].max(q.x);
        e[2] = e[2].min(q.z);
        e[3] = e[3].max(q.z);
    }
    let raw: Vec<Option<glam::DVec2>> = ext.iter().map(|e| (e[0] <= e[1]).then(|| glam::DVec2::new((e[0] + e[1]) / 2.0, (e[2] + e[3]) / 2.0))).collect();
    let filled: Vec<glam::DVec2> = (0..n)
        .map(|i| {
            let near = (0..n).filter(|&k| raw[k].is_some()).min_by_key(|&k| k.abs_diff(i));
            near.and_then(|k| raw[k]).unwrap_or_default()
        })
        .collect();
    (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(2), (i + 2).min(n - 1));
            filled[a..=b].iter().copied().sum::<glam::DVec2>() / (b - a + 1) as f64
        })
        .collect()
}
