//! Corrective shapes: two sparse, volume-preserving morph targets per joint, `flex_<J>` and `ext_<J>`,
//! weighted `w_flex = max(0, f − rest) / (max − rest)`, `w_ext = max(0, rest − f) / (rest − min)` (both in
//! [0, 1]) from the joint's flexion `f`. Each is a smooth swelling along the bind normals within [`REACH`]
//! vertebrae of the joint, kept off where plain skinning compresses the surface, scaled so that the joint
//! alone at its limit keeps the volume. Why and how: docs/design/body.md ("Correctives and mesh quality").

use glam::{DAffine3, DVec3, Quat, Vec3};
use rayon::prelude::*;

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

/// Half-width of a joint's swelling along the spine, in vertebrae (its window falls to 0 this far from
/// the seam): wide enough that neighbouring swellings overlap into one smooth field.
pub const REACH: f64 = 2.5;

/// Laplacian smoothing passes over the swelling's amplitude along the surface.
const SMOOTHING: usize = 8;

/// The paper's Figure 1–6 targets (flexion, axial, lateral sums, degrees): poses the fit checks for folds.
pub const FIGURE_TARGETS: [[f64; 3]; 6] =
    [[-52.0, 58.0, -7.0], [-1.0, -60.0, -6.0], [3.0, -42.0, 23.0], [-10.0, 108.0, -45.0], [18.0, 108.0, -68.0], [-33.0, 39.0, 6.0]];

/// Further targets (flexion, axial, lateral sums, degrees) the fit checks for folds besides the
/// [`FIGURE_TARGETS`]: the roll's deepest forward bend, where the belly's swellings fold under the chest.
const CHECKED_BENDS: [[f64; 3]; 1] = [[95.0, 0.0, 0.0]];

/// Adjacent triangles turning by more than this in a checked pose (degrees) damp the swelling round
/// them (a margin below [`crate::meshcheck::FOLD_DEGREES`]).
const FOLD_MARGIN: f64 = 115.0;

/// Rounds of damping the swelling round folds.
const DAMPING_ROUNDS: usize = 8;

/// Builds the corrective morphs of a skinned mesh: two per rig joint, in rig order `[flex_J0, ext_J0,
/// flex_J1, …]`, matching [`weights`]. The mesh must be bound in the rig's rest pose on `skel`; only its
/// positions, normals, triangles and skin weights are used (no assumption about its layout).
///
/// Shape of joint `J` towards one flexion limit: every vertex moves along its bind normal by
/// `s · S[g(σ_i − σ_J) · c_i² · m_i] · m_i`, `S` the smoothing along the surface, where `σ_i` is the vertex's place along
/// the spine from its skin weights ([`spine_coordinates`]), `σ_J` the seam's, `g(x) = cos²(πx / 2R)`
/// for `|x| < R` ([`REACH`] vertebrae, so neighbouring swellings overlap into one smooth field), `c_i`
/// the area ratio of the vertex's triangles under plain skinning at that limit, capped at 1 (a
/// compressed surface is not pushed: that is what would crumple it into a fin), and `m_i` a damping
/// mask, 1 unless the checked poses (the [`FIGURE_TARGETS`] and [`CHECKED_BENDS`]) fold or cross near
/// the vertex. The scale `s` cancels the volume change of `J` alone at the limit:
/// `s = −ΔV_pose / ΔV_shape`.
pub fn build(rig: &Rig, skel: &Skeleton, mesh: &TorsoMesh) -> Vec<Morph> {
    let nv = mesh.positions.len();
    let neighbours = vertex_neighbours_cached(nv, &mesh.indices);
    let bind = skel.pose_world(&rig.rest_pose());
    let weld = crate::meshcheck::weld(&mesh.positions);
    let topology = topology_cached(&weld, &mesh.indices);
    let normals_of = |p: &[Vec3]| crate::meshcheck::face_normals(p, &mesh.indices);
    let checked: Vec<Vec<Angles>> = FIGURE_TARGETS
        .iter()
        .chain(&CHECKED_BENDS)
        .filter_map(|t| crate::bend::bend(rig, &rig.rest_pose(), &crate::bend::BendParams::new(rig.len(), Angles::from_array(*t))).ok().map(|r| r.joints))
        .collect();
    let mut mask = vec![1.0; nv];
    // What does not depend on the damping mask (supports, plain skinning at each limit, its volume
    // change) is prepared once per shape; each fit only redoes the masked amplitude and the scale.
    let fitting = Fitting::new(rig, skel, mesh, &neighbours, weld);
    let prepared: Vec<Prepared> = (0..rig.len()).into_par_iter().flat_map_iter(|j| fitting.prepare(j)).collect();
    let reachable = reachable_triangles(mesh, &prepared);
    let check = Check { rig, mesh, topology: &topology, bind_normals: &normals_of(&mesh.positions), reachable: &reachable };
    let mut poses: Vec<CheckedPose> = checked.into_par_iter().map(|pose| CheckedPose::new(&check, skel, &bind, pose)).collect();
    let mut fits: Vec<Fit> = prepared.par_iter().map(|p| fitting.shape(p, &mask)).collect();
    let mut morphs: Vec<Morph> = fits.iter().map(|f| f.morph.clone()).collect();
    for _ in 0..DAMPING_ROUNDS {
        // The checked poses are independent: each marks the vertices round what it finds.
        let found: Vec<Vec<bool>> = poses.par_iter_mut().map(|p| p.defects(&check, &morphs)).collect();
        let mut hit = vec![0.0; nv];
        let mut any = false;
        for f in &found {
            for (h, &f) in hit.iter_mut().zip(f) {
                if f {
                    *h = 1.0;
                    any = true;
                }
            }
        }
        if !any {
            break;
        }
        let reach = dilate(&hit, &neighbours, SMOOTHING);
        smooth_on(&mut hit, &neighbours, &reach, SMOOTHING);
        let peak = hit.iter().copied().fold(0.0, f64::max);
        let mut changed = vec![false; nv];
        for ((m, h), c) in mask.iter_mut().zip(&hit).zip(&mut changed) {
            let next = *m * (1.0 - (2.0 * h / peak).min(1.0));
            *c = next != *m;
            *m = next;
        }
        // A shape none of whose support changed is kept as it was (its fit would give the same shape);
        // the others redo only what the changed mask reaches.
        fits.par_iter_mut().zip(&prepared).for_each(|(fit, p)| fitting.refit(p, fit, &mask, &changed));
        morphs = fits.iter().map(|f| f.morph.clone()).collect();
    }
    morphs
}

/// What every checked pose of one fit shares.
struct Check<'a> {
    rig: &'a Rig,
    mesh: &'a TorsoMesh,
    topology: &'a crate::meshcheck::Topology,
    bind_normals: &'a [DVec3],
    /// Per triangle, whether one of the shapes can move one of its vertices: only those triangles can
    /// lie elsewhere than plain skinning puts them.
    reachable: &'a [bool],
}

/// The triangles with a vertex that one of the `prepared` shapes moves.
fn reachable_triangles(mesh: &TorsoMesh, prepared: &[Prepared]) -> Vec<bool> {
    let mut reach = vec![false; mesh.positions.len()];
    for i in prepared.iter().flat_map(|p| &p.indices) {
        reach[*i as usize] = true;
    }
    mesh.indices.chunks_exact(3).map(|t| t.iter().any(|&i| reach[i as usize])).collect()
}

/// Triangle pairs (triangle numbers, `a < b`).
type Pairs = Vec<(u32, u32)>;

/// One pose the fit checks for the folds and crossings its shapes make: plain skinning there, and
/// what the last check found.
struct CheckedPose {
    angles: Vec<Angles>,
    skinning: Vec<DAffine3>,
    plain: Vec<Vec3>,
    plain_normals: Vec<DVec3>,
    /// The grid of plain skinning, where only reachable triangles move.
    grid: crate::meshcheck::PinnedGrid,
    /// The positions of the last check and the crossing pairs found there (not known): a later check
    /// retests only the pairs with a triangle that moved since, as a pair's crossing depends only on
    /// its six corners.
    last: Option<(Vec<Vec3>, Pairs)>,
}

impl CheckedPose {
    fn new(check: &Check, skel: &Skeleton, bind: &[DAffine3], angles: Vec<Angles>) -> CheckedPose {
        let world = skel.pose_world(&angles);
        let plain = torso::skin(check.mesh, bind, &world);
        let skinning = bind.iter().zip(&world).map(|(b, p)| *p * b.inverse()).collect();
        let indices = &check.mesh.indices;
        let grid = crate::meshcheck::PinnedGrid::new(&plain, indices, check.reachable);
        let plain_normals = crate::meshcheck::face_normals(&plain, indices);
        CheckedPose { angles, skinning, plain, plain_normals, grid, last: None }
    }

    /// Per vertex, whether it belongs to a pair of triangles that the `morphs` fold (adjacent, beyond
    /// [`FOLD_MARGIN`] and more than at bind or under plain skinning) or make cross in this pose.
    fn defects(&mut self, check: &Check, morphs: &[Morph]) -> Vec<bool> {
        let mesh = check.mesh;
        let nv = mesh.positions.len();
        let mut hit = vec![false; nv];
        // Only triangles with a vertex the shapes move can differ from plain skinning (whose folds
        // do not count): the others keep plain skinning's positions and normals.
        let moved = apply(&mesh.positions, morphs, &weights(check.rig, &self.angles));
        let changed: Vec<bool> = moved.iter().zip(&mesh.positions).map(|(m, p)| m.to_array().map(f32::to_bits) != p.to_array().map(f32::to_bits)).collect();
        let posed: Vec<Vec3> = (0..nv).map(|i| if changed[i] { skin_vertex(mesh, moved[i], i, &self.skinning) } else { self.plain[i] }).collect();
        let affected: Vec<bool> = mesh.indices.chunks_exact(3).map(|t| t.iter().any(|&i| changed[i as usize])).collect();
        let shaped: Vec<DVec3> = mesh
            .indices
            .chunks_exact(3)
            .zip(&affected)
            .map(|(t, &a)| {
                if !a {
                    return DVec3::ZERO;
                }
                let [a, b, c] = [t[0], t[1], t[2]].map(|i| posed[i as usize].as_dvec3());
                (b - a).cross(c - a).normalize_or_zero()
            })
            .collect();
        let mut mark = |t: usize| {
            for &i in &mesh.indices[3 * t..3 * t + 3] {
                hit[i as usize] = true;
            }
        };
        for (a, b) in self.crossings(check, &posed, &affected) {
            mark(a as usize);
            mark(b as usize);
        }
        let n = |t: usize| if affected[t] { shaped[t] } else { self.plain_normals[t] };
        for &(a, b) in check.topology.adjacent_pairs() {
            let (a, b) = (a as usize, b as usize);
            if !(affected[a] || affected[b]) {
                continue;
            }
            let (na, nb) = (n(a), n(b));
            // Below the margin's cosine (with room for rounding) the angle cannot pass it.
            if na.dot(nb) > FOLD_MARGIN_COS + 1e-6 {
                continue;
            }
            let d = crate::meshcheck::dihedral(na, nb);
            // Only folds the shapes make (or deepen), not those of the bind mesh or of plain skinning.
            let (bn, pn) = (check.bind_normals, &self.plain_normals);
            if d > FOLD_MARGIN && d > crate::meshcheck::dihedral(bn[a], bn[b]) + 1.0 && d > crate::meshcheck::dihedral(pn[a], pn[b]) + 1.0 {
                mark(a);
                mark(b);
            }
        }
        hit
    }

    /// The pairs that cross at `posed` but are not known (crossing at bind or under plain skinning
    /// too: the shapes did not make them), testing on the first check only the pairs with a triangle
    /// marked in `moved` (the others lie where plain skinning puts them), and later only those with a
    /// triangle whose corners moved since the last check.
    fn crossings(&mut self, check: &Check, posed: &[Vec3], moved: &[bool]) -> Vec<(u32, u32)> {
        let indices = &check.mesh.indices;
        let (grid, plain) = (&mut self.grid, &self.plain);
        // Each found pair shares no vertex and has a moved triangle; it is known if it has a reachable
        // triangle and crosses at bind or under plain skinning (the pair test of the full pass there).
        let known = |&(a, b): &(u32, u32)| {
            let (a, b) = (a as usize, b as usize);
            let topology = check.topology;
            (check.reachable[a] || check.reachable[b])
                && (topology.pair_intersects(&check.mesh.positions, indices, a, b) || topology.pair_intersects(plain, indices, a, b))
        };
        let mut found = |touching: &[bool]| -> Vec<(u32, u32)> {
            let pairs = grid.intersections_touching(check.topology, posed, indices, touching);
            pairs.into_iter().filter(|p| !known(p)).collect()
        };
        let pairs = match self.last.take() {
            None => found(moved),
            Some((before, pairs)) => {
                let bits = |p: &Vec3| p.to_array().map(f32::to_bits);
                let stirred: Vec<bool> = indices.chunks_exact(3).map(|t| t.iter().any(|&i| bits(&posed[i as usize]) != bits(&before[i as usize]))).collect();
                let kept = pairs.into_iter().filter(|&(a, b)| !stirred[a as usize] && !stirred[b as usize]);
                kept.chain(found(&stirred)).collect()
            }
        };
        self.last = Some((posed.to_vec(), pairs.clone()));
        pairs
    }
}

/// The cosine of [`FOLD_MARGIN`].
const FOLD_MARGIN_COS: f64 = -0.42261826174069944;

/// What every shape of one fit shares.
struct Fitting<'a> {
    rig: &'a Rig,
    skel: &'a Skeleton,
    mesh: &'a TorsoMesh,
    /// The shapes are computed on welded vertices, one per bind position (a UV seam stores its points
    /// twice, with different UVs, normals on a cut's rim): each vertex's weld (the lowest index at its
    /// position, bit for bit), the vertices of each weld from `members[member_start[w]]` to
    /// `members[member_start[w + 1]]` (indexed by weld, increasing), each weld's neighbours (welds;
    /// empty for a vertex that is not its own weld), its normal (the same for every twin) and its
    /// triangles (increasing), so that both twins of a seam point get the same offset, bit for bit.
    weld: Vec<u32>,
    members: Vec<u32>,
    member_start: Vec<u32>,
    neighbours: Vec<Vec<u32>>,
    normals: Vec<Vec3>,
    bind_inv: Vec<DAffine3>,
    /// The skinning matrices of the rest pose (`bind · bind⁻¹`, not exactly the identity), the vertices
    /// skinned with them, each triangle's term of [`torso::volume`] there and its (doubled) bind area.
    rest_skinning: Vec<DAffine3>,
    rest_bent: Vec<Vec3>,
    rest_terms: Vec<f64>,
    bind_area: Vec<f64>,
    v0: f64,
    sigma: Vec<f64>,
    share: Vec<f64>,
    /// The triangles of each vertex, increasing.
    triangles_of: Vec<Vec<u32>>,
    /// The triangles of each weld (see `weld`), increasing.
    weld_triangles: Vec<Vec<u32>>,
}

/// The part of one shape's fit that the damping mask does not change, on the vertices the shape can
/// reach: its smoothing region `active` (welds, see [`Fitting`]), numbered locally (slot `active.len()`
/// is a constant 0 for neighbours outside it, where every amplitude stays 0).
struct Prepared {
    name: String,
    /// The welds of the window's (unsmoothed) support, increasing, their local slots, and there the
    /// window times the squared area ratio of plain skinning at the limit (capped at 1).
    support: Vec<u32>,
    support_local: Vec<u32>,
    base: Vec<f64>,
    /// Where smoothing can reach ([`dilate`] of the support), increasing, and each one's neighbours
    /// (local slots, in the order of [`vertex_neighbours`]) from `nb_start[l]` to `nb_start[l + 1]`.
    active: Vec<u32>,
    nb_start: Vec<u32>,
    nb_list: Vec<u32>,
    /// The shape's vertices (its smoothed window above 1e-3, every twin of a weld), increasing, and
    /// their welds' local slots; none when the mesh has no vertex near the seam.
    indices: Vec<u32>,
    indices_local: Vec<u32>,
    /// The skinning matrices at the limit, and the triangles the shape moves in the order its fit sums
    /// them: per corner its place in `indices` (`u32::MAX`: not moved) and its plain-skinned position,
    /// and the triangle's [`tet_volume`] there.
    skinning: Vec<DAffine3>,
    triangles: Vec<([u32; 3], [Vec3; 3], f64)>,
    /// Plain skinning's volume change at the limit, of the whole mesh (its rounding is part of the
    /// fitted scale).
    d_bent: f64,
}

/// One step of [`smooth_on`] at local slot `l` (see [`Prepared`]): the same arithmetic in the same order.
fn smoothed_at(values: &[f64], nb_start: &[u32], nb_list: &[u32], l: usize) -> f64 {
    let nb = &nb_list[nb_start[l] as usize..nb_start[l + 1] as usize];
    if nb.is_empty() {
        values[l]
    } else {
        let mean = nb.iter().map(|&k| values[k as usize]).sum::<f64>() / nb.len() as f64;
        0.5 * (values[l] + mean)
    }
}

/// One shape's fit, and what a refit under a changed mask reuses: the amplitude after each smoothing
/// pass (local slots, [`SMOOTHING`] + 1 of them), the unit shape and it skinned at the limit (per
/// vertex of the shape), and each moved triangle's volume change.
struct Fit {
    morph: Morph,
    passes: Vec<Vec<f64>>,
    unit: Vec<Vec3>,
    moved: Vec<Vec3>,
    terms: Vec<f64>,
}

impl<'a> Fitting<'a> {
    /// The fit of `mesh`'s shapes, `neighbours` being its vertices' ([`vertex_neighbours`]) and `weld`
    /// its vertices' welds ([`crate::meshcheck::weld`] of its positions).
    fn new(rig: &'a Rig, skel: &'a Skeleton, mesh: &'a TorsoMesh, neighbours: &[Vec<u32>], weld: Vec<u32>) -> Fitting<'a> {
        let nv = mesh.positions.len();
        let bind = skel.pose_world(&rig.rest_pose());
        let mut triangles_of = vec![Vec::new(); nv];
        for (t, tri) in mesh.indices.chunks_exact(3).enumerate() {
            for &i in tri {
                if triangles_of[i as usize].last() != Some(&(t as u32)) {
                    triangles_of[i as usize].push(t as u32);
                }
            }
        }
        let welded = Welded::new(mesh, weld, neighbours, &triangles_of);
        let bind_inv: Vec<DAffine3> = bind.iter().map(|b| b.inverse()).collect();
        let rest_skinning: Vec<DAffine3> = bind.iter().zip(&bind_inv).map(|(w, b)| *w * *b).collect();
        let rest_bent: Vec<Vec3> = (0..mesh.positions.len()).map(|i| skin_vertex(mesh, mesh.positions[i], i, &rest_skinning)).collect();
        Fitting {
            rig,
            skel,
            mesh,
            weld: welded.weld,
            members: welded.members,
            member_start: welded.member_start,
            neighbours: welded.neighbours,
            normals: welded.normals,
            weld_triangles: welded.triangles,
            rest_terms: mesh.indices.chunks_exact(3).map(|t| volume_term(&rest_bent, t)).collect(),
            bind_area: mesh.indices.chunks_exact(3).map(|t| triangle_area(t.iter().map(|&v| mesh.positions[v as usize]))).collect(),
            rest_skinning,
            rest_bent,
            bind_inv,
            v0: torso::volume(&mesh.positions, &mesh.indices),
            sigma: spine_coordinates(skel, mesh),
            share: chain_shares(skel, mesh),
            triangles_of,
        }
    }

    /// The two shapes of joint `j` (flexion, extension) up to their mask: the support and area
    /// ratios, plain skinning at each limit and its volume change.
    fn prepare(&self, j: usize) -> [Prepared; 2] {
        let (rig, skel, mesh, neighbours) = (self.rig, self.skel, self.mesh, &self.neighbours);
        let nv = mesh.positions.len();
        let joint = &rig.joints[j];
        let seam = skel.node_of_joint(j) as f64 - 0.5;
        let weld = &self.weld;
        // The support is the window's (the same for both shapes of a joint, so they share indices),
        // on the welds the chain carries (limbs hang from chain nodes but do not swell).
        let mut window_at: Vec<f64> =
            (0..nv).map(|i| if weld[i] as usize == i { window((self.sigma[i] - seam) / REACH) * self.share[i] } else { 0.0 }).collect();
        let active = dilate(&window_at, neighbours, SMOOTHING);
        let support: Vec<u32> = (0..nv as u32).filter(|&i| window_at[i as usize] != 0.0).collect();
        let raw: Vec<f64> = support.iter().map(|&i| window_at[i as usize]).collect();
        smooth_on(&mut window_at, neighbours, &active, SMOOTHING);
        let indices: Vec<u32> = (0..nv as u32).filter(|&i| window_at[weld[i as usize] as usize] > 1e-3).collect();
        // Local slots of the active welds (each twin at its weld's), and each vertex's place in
        // `indices`.
        let mut local = vec![active.len() as u32; nv];
        for (l, &w) in active.iter().enumerate() {
            for &i in self.twins(w) {
                local[i as usize] = l as u32;
            }
        }
        let mut place = vec![u32::MAX; nv];
        for (k, &i) in indices.iter().enumerate() {
            place[i as usize] = k as u32;
        }
        let (mut nb_start, mut nb_list) = (vec![0u32], Vec::new());
        for &i in &active {
            nb_list.extend(neighbours[i as usize].iter().map(|&k| local[k as usize]));
            nb_start.push(nb_list.len() as u32);
        }
        let support_local: Vec<u32> = support.iter().map(|&i| local[i as usize]).collect();
        let indices_local: Vec<u32> = indices.iter().map(|&i| local[i as usize]).collect();
        [("flex", joint.limits.flexion[1]), ("ext", joint.limits.flexion[0])].map(|(prefix, limit)| {
            let mut pose = self.rig.rest_pose();
            pose[j].flexion = limit;
            let world = skel.pose_world(&pose);
            let skinning: Vec<DAffine3> = world.iter().zip(&self.bind_inv).map(|(w, b)| *w * *b).collect();
            // Nodes the limit leaves where they are skin as at rest, bit for bit: only the vertices
            // weighted to a moved node are skinned again, and only their triangles' volume terms redone.
            let node_moved: Vec<bool> = skinning.iter().zip(&self.rest_skinning).map(|(a, b)| affine_bits(a) != affine_bits(b)).collect();
            let mut bent = self.rest_bent.clone();
            let mut vertex_moved = vec![false; nv];
            for (i, m) in vertex_moved.iter_mut().enumerate() {
                let (js, ws) = (mesh.joints[i], mesh.weights[i]);
                if (0..4).any(|k| ws[k] != 0.0 && node_moved[js[k] as usize]) {
                    *m = true;
                    bent[i] = skin_vertex(mesh, mesh.positions[i], i, &skinning);
                }
            }
            // Each triangle's (doubled) area at the limit, computed once when first needed; a weld's
            // ratio over all its twins' triangles.
            let mut bent_area = vec![f64::NAN; mesh.indices.len() / 3];
            let mut ratio = |i: usize| {
                let (mut a1, mut a0) = (0.0, 0.0);
                for &t in &self.weld_triangles[i] {
                    let t = t as usize;
                    if bent_area[t].is_nan() {
                        bent_area[t] = triangle_area(mesh.indices[3 * t..3 * t + 3].iter().map(|&v| bent[v as usize]));
                    }
                    a1 += bent_area[t];
                    a0 += self.bind_area[t];
                }
                if a0 > 0.0 { a1 / a0 } else { 1.0 }
            };
            let base = support.iter().zip(&raw).map(|(&i, &w)| w * ratio(i as usize).min(1.0).powi(2)).collect();
            let terms = mesh
                .indices
                .chunks_exact(3)
                .zip(&self.rest_terms)
                .map(|(t, &rest)| if t.iter().any(|&i| vertex_moved[i as usize]) { volume_term(&bent, t) } else { rest });
            let d_bent = terms.sum::<f64>() / 6.0 - self.v0;
            let mut seen = vec![false; mesh.indices.len() / 3];
            let mut triangles = Vec::new();
            for &i in &indices {
                for &t in &self.triangles_of[i as usize] {
                    if !std::mem::replace(&mut seen[t as usize], true) {
                        let tri = &mesh.indices[3 * t as usize..3 * t as usize + 3];
                        let before = [0, 1, 2].map(|c| bent[tri[c] as usize]);
                        triangles.push(([0, 1, 2].map(|c| place[tri[c] as usize]), before, tet_volume(&before)));
                    }
                }
            }
            Prepared {
                name: format!("{prefix}_{}", joint.name),
                support: support.clone(),
                support_local: support_local.clone(),
                base,
                active: active.clone(),
                nb_start: nb_start.clone(),
                nb_list: nb_list.clone(),
                indices: indices.clone(),
                indices_local: indices_local.clone(),
                skinning,
                triangles,
                d_bent,
            }
        })
    }

    /// The shape of `p` under `mask` (one damping factor per vertex): the unit swelling skinned at the
    /// limit, its volume change summed over the triangles it moves, scaled to cancel plain skinning's.
    fn shape(&self, p: &Prepared, mask: &[f64]) -> Fit {
        let mesh = self.mesh;
        if p.indices.is_empty() {
            // No vertex near the seam (a degenerate mesh): keep the layout with one zero offset.
            let morph = Morph { name: p.name.clone(), indices: vec![0], offsets: vec![Vec3::ZERO] };
            return Fit { morph, passes: Vec::new(), unit: Vec::new(), moved: Vec::new(), terms: Vec::new() };
        }
        let mut amp = vec![0.0; p.active.len() + 1];
        for ((&l, &w), &b) in p.support_local.iter().zip(&p.support).zip(&p.base) {
            amp[l as usize] = b * self.weld_mask(w, mask);
        }
        let mut passes = vec![amp];
        for k in 0..SMOOTHING {
            let mut next = passes[k].clone();
            for (l, o) in next[..p.active.len()].iter_mut().enumerate() {
                *o = smoothed_at(&passes[k], &p.nb_start, &p.nb_list, l);
            }
            passes.push(next);
        }
        let amp = &passes[SMOOTHING];
        let unit: Vec<Vec3> = p.indices.iter().zip(&p.indices_local).map(|(&i, &l)| self.unit_at(i, amp[l as usize], mask)).collect();
        // The unit shape skinned: it moves the vertices `indices` only.
        let moved: Vec<Vec3> = p.indices.iter().zip(&unit).map(|(&i, u)| skin_vertex(mesh, mesh.positions[i as usize] + *u, i as usize, &p.skinning)).collect();
        let terms: Vec<f64> = p.triangles.iter().map(|(slots, before, v)| triangle_change(slots, before, *v, &moved)).collect();
        let morph = self.scaled(p, &unit, &terms);
        Fit { morph, passes, unit, moved, terms }
    }

    /// [`Fitting::shape`] of `p` under `mask`, which differs from the mask of `fit` only at the
    /// vertices `changed` marks: only the slots the changed mask reaches through the smoothing are
    /// recomputed (the others would compute the same numbers), and nothing when neither the support
    /// nor the shape's vertices have one.
    fn refit(&self, p: &Prepared, fit: &mut Fit, mask: &[f64], changed: &[bool]) {
        let mesh = self.mesh;
        let changed_at = |w: u32| self.twins(w).iter().any(|&i| changed[i as usize]);
        if p.indices.is_empty() || !(p.support.iter().any(|&w| changed_at(w)) || p.indices.iter().any(|&i| changed[i as usize])) {
            return;
        }
        let n = p.active.len();
        let mut dirty = vec![false; n + 1];
        let mut list: Vec<u32> = Vec::new();
        for ((&l, &w), &b) in p.support_local.iter().zip(&p.support).zip(&p.base) {
            if changed_at(w) {
                fit.passes[0][l as usize] = b * self.weld_mask(w, mask);
                dirty[l as usize] = true;
                list.push(l);
            }
        }
        // A slot of pass k + 1 changes only if it or a neighbour changed in pass k: breadth first from
        // the changed slots, `list[..ends[k]]` are those within k rings.
        let mut ends = vec![list.len()];
        for _ in 0..SMOOTHING {
            let from = if ends.len() > 1 { ends[ends.len() - 2] } else { 0 };
            for at in from..list.len() {
                let l = list[at] as usize;
                for &m in &p.nb_list[p.nb_start[l] as usize..p.nb_start[l + 1] as usize] {
                    if (m as usize) < n && !std::mem::replace(&mut dirty[m as usize], true) {
                        list.push(m);
                    }
                }
            }
            ends.push(list.len());
        }
        for k in 0..SMOOTHING {
            let (before, after) = fit.passes.split_at_mut(k + 1);
            for &l in &list[..ends[k + 1]] {
                after[0][l as usize] = smoothed_at(&before[k], &p.nb_start, &p.nb_list, l as usize);
            }
        }
        let amp = &fit.passes[SMOOTHING];
        for (k, (&i, &l)) in p.indices.iter().zip(&p.indices_local).enumerate() {
            if dirty[l as usize] || changed_at(self.weld[i as usize]) {
                dirty[l as usize] = true;
                fit.unit[k] = self.unit_at(i, amp[l as usize], mask);
                fit.moved[k] = skin_vertex(mesh, mesh.positions[i as usize] + fit.unit[k], i as usize, &p.skinning);
            }
        }
        for ((slots, before, v), term) in p.triangles.iter().zip(&mut fit.terms) {
            if slots.iter().any(|&c| c != u32::MAX && dirty[p.indices_local[c as usize] as usize]) {
                *term = triangle_change(slots, before, *v, &fit.moved);
            }
        }
        fit.morph = self.scaled(p, &fit.unit, &fit.terms);
    }

    /// The unit shape at vertex `i` of smoothed amplitude `amp`: along its weld's normal, damped again
    /// by its weld's mask after the smoothing, so that a vertex the mask turns off does not move
    /// (smoothing alone would carry its neighbours' swelling into it: its gradient is what deepens a
    /// crease plain skinning nearly folds).
    fn unit_at(&self, i: u32, amp: f64, mask: &[f64]) -> Vec3 {
        self.normals[i as usize] * (UNIT * (amp * self.weld_mask(self.weld[i as usize], mask)) as f32)
    }

    /// The vertices of weld `w` (itself first, increasing).
    fn twins(&self, w: u32) -> &[u32] {
        &self.members[self.member_start[w as usize] as usize..self.member_start[w as usize + 1] as usize]
    }

    /// The damping of weld `w`: the least of its twins' in `mask` (a fold on either side of a seam
    /// damps both).
    fn weld_mask(&self, w: u32, mask: &[f64]) -> f64 {
        self.twins(w).iter().map(|&i| mask[i as usize]).fold(f64::INFINITY, f64::min)
    }

    /// The morph of `p` from its unit shape and the volume change of each triangle it moves: scaled
    /// to cancel plain skinning's volume change at the limit.
    fn scaled(&self, p: &Prepared, unit: &[Vec3], terms: &[f64]) -> Morph {
        let mut d_shape = 0.0;
        for t in terms {
            d_shape += t;
        }
        let s = if d_shape.abs() > 1e-12 * self.v0.abs().max(1e-9) { (-p.d_bent / d_shape) as f32 } else { 0.0 };
        Morph { name: p.name.clone(), indices: p.indices.clone(), offsets: unit.iter().map(|u| *u * s).collect() }
    }
}

/// A mesh's vertices welded by bind position (see [`Fitting`]).
struct Welded {
    weld: Vec<u32>,
    members: Vec<u32>,
    member_start: Vec<u32>,
    neighbours: Vec<Vec<u32>>,
    normals: Vec<Vec3>,
    triangles: Vec<Vec<u32>>,
}

impl Welded {
    /// The welds of `mesh` (`weld`: each vertex's, [`crate::meshcheck::weld`] of its positions), given
    /// its vertices' `neighbours` and `triangles_of` (increasing). A weld's normal is its vertex's where
    /// every twin has the same, else their normalized sum.
    fn new(mesh: &TorsoMesh, weld: Vec<u32>, neighbours: &[Vec<u32>], triangles_of: &[Vec<u32>]) -> Welded {
        let nv = mesh.positions.len();
        let mut count = vec![0u32; nv + 1];
        for &w in &weld {
            count[w as usize + 1] += 1;
        }
        let mut member_start = count;
        for k in 0..nv {
            member_start[k + 1] += member_start[k];
        }
        let mut members = vec![0u32; nv];
        let mut fill = member_start.clone();
        for (i, &w) in weld.iter().enumerate() {
            members[fill[w as usize] as usize] = i as u32;
            fill[w as usize] += 1;
        }
        let twins = |w: usize| &members[member_start[w] as usize..member_start[w + 1] as usize];
        let mut welded_neighbours = vec![Vec::new(); nv];
        let mut triangles = vec![Vec::new(); nv];
        let mut normals = mesh.normals.clone();
        for w in 0..nv {
            let group = twins(w);
            if group.is_empty() {
                continue;
            }
            let mut nb: Vec<u32> = group.iter().flat_map(|&i| &neighbours[i as usize]).map(|&k| weld[k as usize]).filter(|&k| k as usize != w).collect();
            nb.sort_unstable();
            nb.dedup();
            welded_neighbours[w] = nb;
            if group.len() == 1 {
                triangles[w] = triangles_of[w].clone();
            } else {
                let mut ts: Vec<u32> = group.iter().flat_map(|&i| triangles_of[i as usize].iter().copied()).collect();
                ts.sort_unstable();
                ts.dedup();
                triangles[w] = ts;
                let n0 = mesh.normals[w];
                let n = if group.iter().all(|&i| mesh.normals[i as usize].to_array().map(f32::to_bits) == n0.to_array().map(f32::to_bits)) {
                    n0
                } else {
                    group.iter().map(|&i| mesh.normals[i as usize].as_dvec3()).sum::<DVec3>().normalize_or(n0.as_dvec3()).as_vec3()
                };
                for &i in group {
                    normals[i as usize] = n;
                }
            }
        }
        Welded { weld, members, member_start, neighbours: welded_neighbours, normals, triangles }
    }
}

/// The volume change of one triangle a shape moves (its corners' places in the shape's vertices,
/// `u32::MAX` where it does not move them, their plain-skinned positions and its tetrahedron's volume
/// there), given the shape's skinned vertices.
fn triangle_change(slots: &[u32; 3], before: &[Vec3; 3], volume_before: f64, moved: &[Vec3]) -> f64 {
    let after = [0, 1, 2].map(|c| if slots[c] != u32::MAX { moved[slots[c] as usize] } else { before[c] });
    tet_volume(&after) - volume_before
}

/// A triangle's term of [`torso::volume`] (six times its tetrahedron's signed volume), the same arithmetic.
fn volume_term(positions: &[Vec3], t: &[u32]) -> f64 {
    let [a, b, c] = [t[0], t[1], t[2]].map(|i| positions[i as usize].as_dvec3());
    a.dot(b.cross(c))
}

/// The bits of an affine map, to tell a node that moved from one that did not (even by rounding).
fn affine_bits(a: &DAffine3) -> [u64; 12] {
    a.to_cols_array().map(f64::to_bits)
}

/// The signed volume of the tetrahedron of a triangle and the origin (its term in [`torso::volume`]).
fn tet_volume(t: &[Vec3]) -> f64 {
    let [a, b, c] = [t[0], t[1], t[2]].map(|p| p.as_dvec3());
    a.dot(b.cross(c)) / 6.0
}

/// Twice a triangle's area (any consistent measure will do for ratios).
fn triangle_area(mut p: impl Iterator<Item = Vec3>) -> f64 {
    let mut next = || p.next().expect("three corners").as_dvec3();
    let (a, b, c) = (next(), next(), next());
    (b - a).cross(c - a).length()
}

/// Displacement magnitude of the unit shape, metres (small, so the fit stays linear).
const UNIT: f32 = 0.01;

/// Linear blend skinning of one vertex: `p` (bind space) with vertex `i`'s weights and per-node
/// skinning matrices (`pose · bind⁻¹`).
fn skin_vertex(mesh: &TorsoMesh, p: Vec3, i: usize, skinning: &[DAffine3]) -> Vec3 {
    let (js, ws) = (mesh.joints[i], mesh.weights[i]);
    let p = p.as_dvec3();
    (0..4).filter(|&k| ws[k] != 0.0).map(|k| f64::from(ws[k]) * skinning[js[k] as usize].transform_point3(p)).sum::<DVec3>().as_vec3()
}

/// Each vertex's place along the spine: the weighted mean of its bones' chain nodes (`sacrum` = 0, the
/// joints' nodes 1..=n bottom to top; any other bone counts as the nearest chain node above it in the
/// hierarchy, i.e. the one it hangs from).
pub fn spine_coordinates(skel: &Skeleton, mesh: &TorsoMesh) -> Vec<f64> {
    let n = skel.joint_count;
    let chain = |mut k: usize| {
        while k > n {
            match skel.parents.get(k).copied().flatten() {
                Some(p) => k = p,
                None => return 0,
            }
        }
        k
    };
    mesh.joints.iter().zip(&mesh.weights).map(|(js, ws)| (0..4).map(|k| f64::from(ws[k]) * chain(js[k] as usize) as f64).sum()).collect()
}

/// Each vertex's share of weight on the vertebral chain's nodes (`sacrum` and the joints; 1 for a mesh
/// skinned to the chain alone, 0 on a limb carried only by its own bones).
pub fn chain_shares(skel: &Skeleton, mesh: &TorsoMesh) -> Vec<f64> {
    let n = skel.joint_count;
    mesh.joints
        .iter()
        .zip(&mesh.weights)
        .map(|(js, ws)| {
            let total: f32 = ws.iter().sum();
            let chain: f32 = (0..4).filter(|&k| js[k] as usize <= n).map(|k| ws[k]).sum();
            if total > 0.0 { f64::from(chain / total) } else { 0.0 }
        })
        .collect()
}

/// The vertices within `rings` edges of a vertex where `values` is non-zero, increasing: where
/// [`smooth_on`] with that many passes can change anything.
fn dilate(values: &[f64], neighbours: &[Vec<u32>], rings: usize) -> Vec<u32> {
    let mut inside: Vec<bool> = values.iter().map(|&v| v != 0.0).collect();
    let mut front: Vec<u32> = (0..values.len() as u32).filter(|&i| inside[i as usize]).collect();
    for _ in 0..rings {
        let mut next = Vec::new();
        for &i in &front {
            for &k in &neighbours[i as usize] {
                if !inside[k as usize] {
                    inside[k as usize] = true;
                    next.push(k);
                }
            }
        }
        front = next;
    }
    (0..values.len() as u32).filter(|&i| inside[i as usize]).collect()
}

/// [`smooth`] restricted to the vertices `active` (from [`dilate`] of the values with at least `passes`
/// rings): the same result, since values outside stay 0.
fn smooth_on(values: &mut [f64], neighbours: &[Vec<u32>], active: &[u32], passes: usize) {
    let mut next = vec![0.0; active.len()];
    for _ in 0..passes {
        for (o, &i) in next.iter_mut().zip(active) {
            let nb = &neighbours[i as usize];
            *o = if nb.is_empty() {
                values[i as usize]
            } else {
                let mean = nb.iter().map(|&k| values[k as usize]).sum::<f64>() / nb.len() as f64;
                0.5 * (values[i as usize] + mean)
            };
        }
        for (&o, &i) in next.iter().zip(active) {
            values[i as usize] = o;
        }
    }
}

/// `cos²(πx/2)` on `|x| < 1`, else 0: a smooth (C¹) bump of height 1 and half-width 1.
fn window(x: f64) -> f64 {
    if x.abs() >= 1.0 { 0.0 } else { (std::f64::consts::FRAC_PI_2 * x).cos().powi(2) }
}

/// [`crate::meshcheck::Topology::welded`] of a mesh's `weld` (its vertices' welds) and triangles,
/// kept for the last mesh seen: a mesh with the same triangles whose vertices weld the same way has
/// the same topology.
fn topology_cached(weld: &[u32], indices: &[u32]) -> std::sync::Arc<crate::meshcheck::Topology> {
    type Cached = (Vec<u32>, Vec<u32>, std::sync::Arc<crate::meshcheck::Topology>);
    static LAST: std::sync::Mutex<Option<Cached>> = std::sync::Mutex::new(None);
    if let Some((w, idx, topology)) = LAST.lock().expect("topology cache").as_ref()
        && w == weld
        && idx == indices
    {
        return topology.clone();
    }
    let topology = std::sync::Arc::new(crate::meshcheck::Topology::welded(weld, indices));
    *LAST.lock().expect("topology cache") = Some((weld.to_vec(), indices.to_vec(), topology.clone()));
    topology
}

/// [`vertex_neighbours`], kept for the last triangle list seen (every figure of a batch has the same).
fn vertex_neighbours_cached(nv: usize, indices: &[u32]) -> std::sync::Arc<Vec<Vec<u32>>> {
    type Cached = (usize, Vec<u32>, std::sync::Arc<Vec<Vec<u32>>>);
    static LAST: std::sync::Mutex<Option<Cached>> = std::sync::Mutex::new(None);
    if let Some((n, idx, nb)) = LAST.lock().expect("neighbour cache").as_ref()
        && *n == nv
        && idx == indices
    {
        return nb.clone();
    }
    let nb = std::sync::Arc::new(vertex_neighbours(nv, indices));
    *LAST.lock().expect("neighbour cache") = Some((nv, indices.to_vec(), nb.clone()));
    nb
}

/// The vertices sharing an edge with each vertex.
fn vertex_neighbours(nv: usize, indices: &[u32]) -> Vec<Vec<u32>> {
    let mut out: Vec<Vec<u32>> = vec![Vec::new(); nv];
    for t in indices.chunks_exact(3) {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            out[a as usize].push(b);
            out[b as usize].push(a);
        }
    }
    for v in &mut out {
        v.sort_unstable();
        v.dedup();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bend::{BendParams, bend};
    use crate::torso::SkinMode;

    fn check_rig(name: &str) {
        let rig = Rig::resolve(name).unwrap();
        let skel = Skeleton::from_rig(&rig);
        let mesh = TorsoMesh::build(&rig, &skel, SkinMode::Smooth);
        let morphs = build(&rig, &skel, &mesh);
        assert_eq!(morphs.len(), 2 * rig.len());
        let bind = skel.pose_world(&rig.rest_pose());
        let v0 = torso::volume(&mesh.positions, &mesh.indices);
        let vol = |pose: &[Angles], corrected: bool| {
            let mut m = mesh.clone();
            if corrected {
                m.positions = apply(&mesh.positions, &morphs, &weights(&rig, pose));
            }
            torso::volume(&torso::skin(&m, &bind, &skel.pose_world(pose)), &m.indices) / v0 - 1.0
        };
        let mut poses: Vec<(String, Vec<Angles>)> = Vec::new();
        for (what, lim) in [("min", 0usize), ("max", 1)] {
            for d in crate::rig::Dof::ALL {
                let p = rig
                    .joints
                    .iter()
                    .map(|j| {
                        let mut a = j.rest;
                        a[d] = j.limits.get(d)[lim];
                        a
                    })
                    .collect();
                poses.push((format!("every {} at {what}", d.name()), p));
            }
            poses.push((format!("everything at {what}"), rig.joints.iter().map(|j| if lim == 0 { j.limits.min() } else { j.limits.max() }).collect()));
        }
        for t in [[-52.0, 58.0, -7.0], [18.0, 108.0, -68.0], [85.0, 0.0, 0.0]] {
            poses.push((format!("bend {t:?}"), bend(&rig, &rig.rest_pose(), &BendParams::new(rig.len(), Angles::from_array(t))).unwrap().joints));
        }
        let plain_worst = poses.iter().map(|(_, p)| vol(p, false).abs()).fold(0.0, f64::max);
        assert!(plain_worst > 0.05, "{name}: plain skinning should lose > 5 % somewhere (else this test proves nothing): {plain_worst}");
        for (what, p) in &poses {
            let dv = vol(p, true);
            assert!(dv.abs() < 0.05, "{name}: {what}: volume changes {:.2} % with correctives", dv * 100.0);
        }
        // At rest every weight is 0, so the corrected mesh is the bind mesh.
        assert!(weights(&rig, &rig.rest_pose()).iter().all(|&w| w == 0.0));
    }

    #[test]
    fn correctives_keep_the_volume_within_5_percent_at_the_extremes() {
        for r in ["adult-average", "male-95", "female-5", "rigs/cervical-25.json"] {
            check_rig(r);
        }
    }

    #[test]
    fn a_masked_vertex_does_not_move_and_a_refit_is_a_fresh_fit() {
        let rig = Rig::default_rig();
        let skel = Skeleton::from_rig(&rig);
        let mesh = TorsoMesh::build(&rig, &skel, SkinMode::Smooth);
        let neighbours = vertex_neighbours(mesh.positions.len(), &mesh.indices);
        let fitting = Fitting::new(&rig, &skel, &mesh, &neighbours, crate::meshcheck::weld(&mesh.positions));
        let j = rig.len() / 2;
        let [p, _] = fitting.prepare(j);
        let ones = vec![1.0; mesh.positions.len()];
        let mut fit = fitting.shape(&p, &ones);
        // Turn off every other vertex of the shape (and its twins, through the weld's least).
        let mut mask = ones.clone();
        let off: Vec<u32> = p.indices.iter().copied().step_by(2).collect();
        for &i in &off {
            mask[i as usize] = 0.0;
        }
        let changed: Vec<bool> = mask.iter().zip(&ones).map(|(a, b)| a != b).collect();
        let fresh = fitting.shape(&p, &mask);
        for &i in &off {
            let k = fresh.morph.indices.binary_search(&i).unwrap();
            assert_eq!(fresh.morph.offsets[k], Vec3::ZERO, "vertex {i} is masked off but moves");
        }
        assert!(fresh.morph.offsets.iter().any(|o| o.length() > 1e-4), "the shape still swells somewhere");
        fitting.refit(&p, &mut fit, &mask, &changed);
        assert_eq!(fit.morph, fresh.morph);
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
