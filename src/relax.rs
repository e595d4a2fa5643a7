//! Relax shapes: pose-space correctives (Lewis, Cordner & Fong 2000) for the folds that plain skinning
//! and the flexion correctives leave in strongly twisted, side-bent poses. One sparse morph
//! `relax_<F>_<A>_<L>` per example pose of [`examples`] whose skinned mesh folds or crosses itself: the
//! bind-space offsets that smooth the posed surface round the defects until it has none. Its weight
//! follows the pose's sums ([`weight`]): 0 at rest, 1 at the example, fading across directions.

use glam::{DMat3, Vec3};
use rayon::prelude::*;

use crate::corrective::{self, FIGURE_TARGETS, Morph};
use crate::meshcheck::{self, Baseline};
use crate::pose::Skeleton;
use crate::rig::{Angles, Rig};
use crate::torso::{self, TorsoMesh};

/// The prefix of every relax shape's name; the rest is the example's sums, e.g. `relax_m10_p108_m45`
/// for (−10°, 108°, −45°).
pub const PREFIX: &str = "relax_";

/// Width of the Gaussian radial basis over the pose's sums (degrees): `φ(r) = exp(−r² / 2σ²)`. Wide
/// enough to cover poses 10–12° from an example, narrow enough that the clips stay clear of them.
pub const SIGMA: f64 = 25.0;

/// Rings of the surface round a defect that each round of smoothing moves (fading to 0 at the last).
const RINGS: usize = 3;

/// Smoothing passes per round (each moves a vertex half way towards its neighbours' mean, times its fade).
const PASSES: usize = 2;

/// Rounds of smoothing at most; each round adds the defects still left to what it smooths round.
const ROUNDS: usize = 12;

/// The example poses (flexion, axial, lateral sums, degrees): the paper's Figure 1–6 targets and their
/// mirror images (axial and lateral negated), so that both sides of the body are corrected alike.
pub fn examples() -> Vec<[f64; 3]> {
    FIGURE_TARGETS.iter().flat_map(|t| [*t, [t[0], -t[1], -t[2]]]).collect()
}

/// The name of the relax shape of `example` (sums in whole degrees): `relax_<F>_<A>_<L>`, each written
/// `p<deg>` or `m<deg>` (a valid USD identifier).
pub fn name(example: [f64; 3]) -> String {
    let part = |x: f64| if x < 0.0 { format!("m{}", -x.round()) } else { format!("p{}", x.round()) };
    format!("{PREFIX}{}_{}_{}", part(example[0]), part(example[1]), part(example[2]))
}

/// The example sums (degrees) a relax shape's name states, or `None` if `name` is not one.
pub fn example_of(name: &str) -> Option<[f64; 3]> {
    let mut parts = name.strip_prefix(PREFIX)?.split('_').map(|p| {
        let (sign, deg) = p.split_at_checked(1)?;
        let deg: f64 = deg.parse().ok()?;
        match sign {
            "p" => Some(deg),
            "m" => Some(-deg),
            _ => None,
        }
    });
    let out = [parts.next()??, parts.next()??, parts.next()??];
    parts.next().is_none().then_some(out)
}

/// The sums over the joints of a pose's flexion, axial and lateral angles (degrees).
pub fn sums(pose: &[Angles]) -> [f64; 3] {
    pose.iter().fold([0.0; 3], |s, a| [s[0] + a.flexion, s[1] + a.axial, s[2] + a.lateral])
}

/// The weights (each clamped to 0..1) of the relax shapes of `examples` at a pose with sums `at`, on a
/// rig whose rest pose has sums `rest` (all degrees): Gaussian radial-basis interpolation ([`SIGMA`])
/// over the sums from rest, the rest pose itself an example with no shape, so each shape weighs 1 at
/// its own example and 0 at rest and at every other example, and fades to 0 far from all of them.
pub fn weights(rest: [f64; 3], at: [f64; 3], examples: &[[f64; 3]]) -> Vec<f32> {
    if examples.is_empty() {
        return Vec::new();
    }
    let mut points = vec![[0.0; 3]];
    points.extend(examples.iter().map(|e| [e[0] - rest[0], e[1] - rest[1], e[2] - rest[2]]));
    let phi = |a: [f64; 3], b: [f64; 3]| (-((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)) / (2.0 * SIGMA * SIGMA)).exp();
    let d = [at[0] - rest[0], at[1] - rest[1], at[2] - rest[2]];
    // Φᵀ x = φ(d) gives the weights x directly (Φ is symmetric): x_i = Σ_k φ(d, p_k) (Φ⁻¹)_ki.
    let n = points.len();
    let mut m: Vec<Vec<f64>> = points.iter().map(|p| points.iter().map(|q| phi(*p, *q)).chain([phi(*p, d)]).collect()).collect();
    for c in 0..n {
        let pivot = (c..n).max_by(|&a, &b| m[a][c].abs().total_cmp(&m[b][c].abs())).expect("c < n");
        m.swap(c, pivot);
        let p = m[c][c];
        if p.abs() < 1e-12 {
            return vec![0.0; examples.len()];
        }
        let row = m[c].clone();
        for (r, line) in m.iter_mut().enumerate() {
            if r != c {
                let f = line[c] / p;
                for (x, y) in line.iter_mut().zip(&row).skip(c) {
                    *x -= f * y;
                }
            }
        }
    }
    (1..n).map(|i| (m[i][n] / m[i][i]).clamp(0.0, 1.0) as f32).collect()
}

/// Per triangle of `mesh`, `Some(node)` when all three vertices hang wholly from one node (they move
/// rigidly together, so the pairs among them cannot cross): [`Baseline::with_rigid_groups`].
pub fn rigid_groups(mesh: &TorsoMesh) -> Vec<Option<u32>> {
    let node = |i: u32| Some(u32::from(mesh.joints[i as usize][0])).filter(|_| mesh.weights[i as usize][0] >= 1.0);
    mesh.indices.chunks_exact(3).map(|t| node(t[0]).filter(|&g| node(t[1]) == Some(g) && node(t[2]) == Some(g))).collect()
}

/// Builds the relax shapes of a mesh bound in the rig's rest pose on `skel` and carrying the flexion
/// correctives `correctives` ([`corrective::build`]), in [`examples`] order. At each example pose (the
/// Bendspine pose reaching its sums from rest, or the whole degrees towards rest of what the rig can
/// reach: e.g. 85° of an axial 108° on adult-average) the mesh is skinned with the correctives at their
/// weights; while it has new folds (over [`meshcheck::FOLD_DEGREES`]) or new crossing pairs, the surface
/// within [`RINGS`] edges of them is smoothed ([`PASSES`] Laplacian passes per round, at most [`ROUNDS`]
/// rounds). The shape is that smoothing taken back to bind space through each vertex's blended skinning
/// matrix, so at weight 1 it gives the smoothed surface exactly. Examples without defects get no shape.
pub fn build(rig: &Rig, skel: &Skeleton, mesh: &TorsoMesh, correctives: &[Morph]) -> Vec<Morph> {
    let rest = rig.rest_pose();
    let bind = skel.pose_world(&rest);
    let base = Baseline::new(&mesh.positions, &mesh.indices).with_rigid_groups(rigid_groups(mesh));
    let weld = meshcheck::weld(&mesh.positions);
    let neighbours = welded_neighbours(&weld, &mesh.indices);
    let pose_at = |t: [f64; 3]| crate::bend::bend(rig, &rest, &crate::bend::BendParams::new(rig.len(), Angles::from_array(t))).ok().map(|r| r.joints);
    // Each example where the rig reaches it, else the sums it reaches, in whole degrees towards 0 (so
    // reachable again): the shape's name states the sums of the very pose it was fitted at.
    let mut reached: Vec<[f64; 3]> = Vec::new();
    for e in examples().into_iter().filter_map(|e| pose_at(e).map(|p| sums(&p).map(|x| (x + 1e-6 * x.signum()).trunc()))) {
        if !reached.contains(&e) {
            reached.push(e);
        }
    }
    let fit = |example: &[f64; 3]| -> Option<Morph> {
        let pose = pose_at(*example)?;
        let world = skel.pose_world(&pose);
        let bound = corrective::apply(&mesh.positions, correctives, &corrective::weights(rig, &pose));
        let before = torso::skin_positions(mesh, &bound, &bind, &world);
        let relaxed = smooth_defects(&base, mesh, &weld, &neighbours, &before)?;
        let skinning: Vec<DMat3> = bind.iter().zip(&world).map(|(b, p)| p.matrix3 * b.matrix3.inverse()).collect();
        let (mut indices, mut offsets) = (Vec::new(), Vec::new());
        for (i, (a, b)) in relaxed.iter().zip(&before).enumerate() {
            let moved = (*a - *b).as_dvec3();
            if moved.length_squared() < 1e-14 {
                continue;
            }
            let (js, ws) = (mesh.joints[i], mesh.weights[i]);
            let blended: DMat3 = (0..4).filter(|&k| ws[k] != 0.0).map(|k| skinning[js[k] as usize] * f64::from(ws[k])).fold(DMat3::ZERO, |s, m| s + m);
            if blended.determinant().abs() < 1e-6 {
                continue;
            }
            indices.push(i as u32);
            offsets.push((blended.inverse() * moved).as_vec3());
        }
        (!indices.is_empty()).then(|| Morph { name: name(*example), indices, offsets })
    };
    reached.par_iter().filter_map(fit).collect()
}

/// `posed` smoothed round its new folds and crossings until it has none (or [`ROUNDS`] are spent);
/// `None` when it has none to begin with.
fn smooth_defects(base: &Baseline, mesh: &TorsoMesh, weld: &[u32], neighbours: &[Vec<u32>], posed: &[Vec3]) -> Option<Vec<Vec3>> {
    let nv = posed.len();
    let mut x = posed.to_vec();
    let mut seeds = vec![false; nv];
    let mut clean = false;
    let mut moved = vec![false; mesh.indices.len() / 3];
    for round in 0..=ROUNDS {
        // After the first round only pairs with a smoothed triangle can have changed (every defect
        // found is smoothed round, so none is left outside what moved).
        let crossings = base.new_intersections_touching(&x, (round > 0).then_some(&moved[..]));
        let defects: Vec<u32> = base.new_folds(&x).into_iter().flat_map(|((a, b), _)| [a, b]).chain(crossings.into_iter().flat_map(|(a, b)| [a, b])).collect();
        if defects.is_empty() && (round == 0 || clean) {
            return (round > 0).then_some(x);
        }
        if round == ROUNDS {
            break;
        }
        // One more round once clean, for a margin: the shape's f32 offsets must keep it clean.
        clean = defects.is_empty();
        for t in defects {
            for k in 0..3 {
                seeds[weld[mesh.indices[3 * t as usize + k] as usize] as usize] = true;
            }
        }
        let fade = fade_from(&seeds, neighbours);
        for (t, m) in mesh.indices.chunks_exact(3).zip(&mut moved) {
            *m |= t.iter().any(|&v| fade[weld[v as usize] as usize] > 0.0);
        }
        for _ in 0..PASSES {
            let prev = x.clone();
            for (i, &f) in fade.iter().enumerate() {
                if f > 0.0 {
                    let mean = neighbours[i].iter().map(|&j| prev[j as usize]).sum::<Vec3>() / neighbours[i].len() as f32;
                    x[i] = prev[i] + 0.5 * f * (mean - prev[i]);
                }
            }
            for (i, &r) in weld.iter().enumerate() {
                if r as usize != i {
                    x[i] = x[r as usize];
                }
            }
        }
    }
    Some(x)
}

/// Per welded vertex, how much smoothing moves it: `smoothstep(1 − r / (RINGS + 1))` at `r` edges from
/// the nearest seed (1 on a seed), 0 beyond [`RINGS`] and on vertices that are not their weld's
/// representative.
fn fade_from(seeds: &[bool], neighbours: &[Vec<u32>]) -> Vec<f32> {
    let mut ring = vec![usize::MAX; seeds.len()];
    let mut front: Vec<usize> = (0..seeds.len()).filter(|&i| seeds[i]).collect();
    for &i in &front {
        ring[i] = 0;
    }
    for r in 1..=RINGS {
        let mut next = Vec::new();
        for &i in &front {
            for &j in &neighbours[i] {
                if ring[j as usize] == usize::MAX {
                    ring[j as usize] = r;
                    next.push(j as usize);
                }
            }
        }
        front = next;
    }
    ring.iter()
        .map(|&r| {
            if r == usize::MAX {
                return 0.0;
            }
            let u = 1.0 - r as f32 / (RINGS as f32 + 1.0);
            u * u * (3.0 - 2.0 * u)
        })
        .collect()
}

/// Per vertex, its welded neighbours (over weld representatives; empty for the others).
fn welded_neighbours(weld: &[u32], indices: &[u32]) -> Vec<Vec<u32>> {
    let mut nb: Vec<Vec<u32>> = vec![Vec::new(); weld.len()];
    for t in indices.chunks_exact(3) {
        for k in 0..3 {
            let (a, b) = (weld[t[k] as usize], weld[t[(k + 1) % 3] as usize]);
            if a != b {
                if !nb[a as usize].contains(&b) {
                    nb[a as usize].push(b);
                }
                if !nb[b as usize].contains(&a) {
                    nb[b as usize].push(a);
                }
            }
        }
    }
    nb
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_state_their_examples() {
        for e in examples() {
            assert_eq!(example_of(&name(e)), Some(e), "{}", name(e));
        }
        assert_eq!(name([-10.0, 108.0, -45.0]), "relax_m10_p108_m45");
        for bad in ["relax_m10_p108", "relax_x1_p2_p3", "relax_m1_p2_p3_p4", "flex_T1_T2", "relax_m_p1_p1"] {
            assert_eq!(example_of(bad), None, "{bad}");
        }
    }

    #[test]
    fn weights_are_zero_at_rest_one_at_their_example_and_zero_at_the_others() {
        for rig in crate::rig::BUILTIN_RIGS {
            let rig = Rig::resolve(rig).unwrap();
            let rest = sums(&rig.rest_pose());
            let ex = examples();
            assert!(weights(rest, rest, &ex).iter().all(|w| w.abs() < 1e-6));
            for (i, e) in ex.iter().enumerate() {
                let w = weights(rest, *e, &ex);
                for (j, w) in w.iter().enumerate() {
                    assert!((w - f32::from(i == j)).abs() < 1e-5, "{} at {}: {w}", name(ex[j]), name(*e));
                }
                // One example alone: from rest to it the weight rises steadily from 0 to 1; far away, 0.
                let along: Vec<f32> = (0..=10)
                    .map(|k| {
                        let f = k as f64 / 10.0;
                        weights(rest, [rest[0] + f * (e[0] - rest[0]), rest[1] + f * (e[1] - rest[1]), rest[2] + f * (e[2] - rest[2])], &[*e])[0]
                    })
                    .collect();
                assert!(along.windows(2).all(|w| w[1] >= w[0]) && along[5] > 0.0 && along[5] < 1.0, "{}: {along:?}", name(*e));
                let far = [rest[0] + 5.0 * (e[0] - rest[0]), rest[1] + 5.0 * (e[1] - rest[1]), rest[2] + 5.0 * (e[2] - rest[2])];
                assert!(weights(rest, far, &[*e])[0] < 1e-3, "{} far: {} rest {rest:?}", name(*e), weights(rest, far, &[*e])[0]);
            }
        }
        assert!(weights([0.0; 3], [1.0; 3], &[]).is_empty());
    }
}
