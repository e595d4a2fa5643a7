//! Binding a skinned character to the vertebral spine, mesh-agnostically: the built-in body and users'
//! characters go through the same [`bind`].
//!
//! Input: a [`Character`] (a skinned mesh over named bones with world rest transforms and parents) and
//! which of its bones are the spine. Output ([`Bound`]): the rig's vertebral chain placed inside the mesh
//! (its vertebral bodies `back_depth` in front of the back skin: the chain tilted and moved in depth to
//! follow the back), the spine weights
//! split into slices along the chain (blended across the seams or rigid), every other weight unchanged,
//! and every other bone kept with its world rest transform, re-parented onto the vertebra at its level
//! when its parent was a spine bone. See docs/design/body.md ("Body and binding").

use glam::{DAffine3, DQuat, DVec3, Vec3};

use crate::error::{Error, Result};
use crate::pose::Skeleton;
use crate::rig::Rig;
use crate::torso::{SkinMode, TorsoMesh};

/// A skinned triangle mesh in its bind pose, world space, metres: positions, normals, UVs (optional),
/// triangles and up to four `(bone, weight)` influences per vertex. Before [`bind`] the joint indices
/// name [`Character::bones`]; after it they name the nodes of [`Bound::skeleton`].
pub type SkinnedMesh = TorsoMesh;

/// One bone of a character: its name, parent (an index into the same list, before it) and world rest
/// transform (rotation and translation; metres).
#[derive(Clone, Debug, PartialEq)]
pub struct Bone {
    /// Bone name (kept on the bound skeleton; must not be a vertebral chain name).
    pub name: String,
    /// Parent bone, `None` for a root.
    pub parent: Option<usize>,
    /// World transform in the rest (bind) pose.
    pub rest: DAffine3,
}

/// A skinned character: a mesh whose joint indices name `bones`.
#[derive(Clone, Debug, PartialEq)]
pub struct Character {
    /// The mesh in the bind pose.
    pub mesh: SkinnedMesh,
    /// Bones, parent before child.
    pub bones: Vec<Bone>,
}

/// How [`bind`] places the chain and splits the spine weights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BindOptions {
    /// `Smooth` blends each vertex between the two slices at a seam over `seam` of the shorter
    /// neighbouring segment, widening to the whole segment in front of the chain (from about the
    /// back depth forward);
    /// `Slices` gives every vertex wholly to its slice (rigid slices).
    pub mode: SkinMode,
    /// Distance from the vertebral-body centres forward of the back skin, metres (the rig's
    /// `anthropometry.back_depth`).
    pub back_depth: f64,
    /// World height of the chain's root (`sacrum`, the S1 end plate), metres; `None` puts it at the head
    /// of the lowest spine bone.
    pub sacrum_height: Option<f64>,
    /// World position of the `head` end site (e.g. the top of the head), metres; `None` keeps the rig's
    /// `head_height` above the top joint.
    pub head_site: Option<DVec3>,
    /// Smooth mode: the blend width at a seam as a fraction of the shorter neighbouring segment
    /// (0 = a hard seam, 1 = the whole segment) at the back and sides; the front blends over the whole
    /// segment whatever it is (unless 0).
    pub seam: f64,
    /// The most the belly may lie in front of a lumbar vertebral body, in lengths of its segment
    /// (`None`: no limit): where it lies farther, the whole chain moves forward until it does not
    /// (flexion compresses the front in proportion). The built-in figure uses [`LUMBAR_FRONT`].
    pub lumbar_front: Option<f64>,
}

impl BindOptions {
    /// Options for `rig`: smooth skin, its back depth, sacrum at the lowest spine bone, its head height,
    /// seams blended over 0.8 of a segment, the belly at most [`LUMBAR_FRONT`] segments in front of the chain.
    pub fn for_rig(rig: &Rig) -> BindOptions {
        BindOptions {
            mode: SkinMode::Smooth,
            back_depth: rig.anthropometry.back_depth,
            sacrum_height: None,
            head_site: None,
            seam: 0.8,
            lumbar_front: Some(LUMBAR_FRONT),
        }
    }
}

/// The most the belly lies in front of a lumbar vertebral body, in lengths of its segment
/// ([`BindOptions::lumbar_front`]; a ratio): deep flexion compresses the front of each seam by its
/// flexion times that depth over the segment's length, so a body deep for its spine's length (a short
/// one keeps more of its girth than of its height) folded its belly in the roll. The chain moves 0–2.6 cm
/// forward on the built-in rigs and on adult-average re-sized over 1.45–1.95 m.
pub const LUMBAR_FRONT: f64 = 3.7;

/// The result of [`bind`].
#[derive(Clone, Debug, PartialEq)]
pub struct Bound {
    /// The rig's chain (`sacrum`, joints bottom to top, `head`) placed in the mesh, followed by every
    /// non-spine bone (parent before child, fixed local rotations in `extra_rotations`).
    pub skeleton: Skeleton,
    /// The mesh with its weights re-expressed on `skeleton`'s nodes.
    pub mesh: SkinnedMesh,
    /// For each input bone, its node in `skeleton`, or `None` for a spine bone (replaced by the chain).
    pub bone_nodes: Vec<Option<usize>>,
}

fn bad(field: impl Into<String>, problem: impl Into<String>) -> Error {
    Error::invalid("bind", field, problem)
}

fn smoothstep(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// Where a smooth seam widens in front of the chain, as fractions of the back depth forward of the
/// joint node: behind `FRONT_SEAM.0` the seam blends over `BindOptions::seam` of the shorter segment
/// (smoothstep), from `FRONT_SEAM.1` on over the whole of it, linearly; smoothstep between.
const FRONT_SEAM: (f64, f64) = (0.8, 1.6);

/// The seams of a placed chain: one plane per joint node (through the node, normal along the chain).
#[derive(Clone, Debug)]
struct Seams {
    centres: Vec<DVec3>,
    normals: Vec<DVec3>,
    /// Per seam, the forward direction (the figure's front, +Z at rest, across the normal).
    fronts: Vec<DVec3>,
    /// Half-width of the blend at each seam, metres (0 = hard).
    half: Vec<f64>,
    /// Half-width of the blend in front of the chain: half the shorter segment, metres (0 = hard).
    front_half: Vec<f64>,
    /// Depths in front of the nodes where the front blend starts and is whole, metres.
    front: (f64, f64),
}

impl Seams {
    /// Seams at the joint nodes `1..=n` of `world` (rest pose); `head` closes the top segment.
    fn new(skel: &Skeleton, world: &[DAffine3], opts: &BindOptions) -> Seams {
        let n = skel.joint_count;
        let at = |i: usize| world[i].translation;
        let front = (FRONT_SEAM.0 * opts.back_depth, FRONT_SEAM.1 * opts.back_depth);
        let mut s = Seams { centres: Vec::new(), normals: Vec::new(), fronts: Vec::new(), half: Vec::new(), front_half: Vec::new(), front };
        let smooth = opts.mode == SkinMode::Smooth;
        for i in 1..=n {
            let (below, above) = (at(i - 1), at(i + 1));
            let c = at(i);
            let normal = (above - below).normalize_or(DVec3::Y);
            s.centres.push(c);
            s.normals.push(normal);
            s.fronts.push(DVec3::X.cross(normal).normalize_or(DVec3::Z));
            let shorter = (c - below).length().min((above - c).length());
            s.half.push(if smooth { 0.5 * opts.seam.clamp(0.0, 1.0) * shorter } else { 0.0 });
            s.front_half.push(if smooth { 0.5 * shorter } else { 0.0 });
        }
        s
    }

    /// The ramp across seam `k` (0-based) at `p`: 0 well below it, 1 well above; a step at a hard
    /// seam, otherwise a smoothstep over `half[k]` either side, turning into a linear ramp over
    /// `front_half[k]` in front of the chain.
    fn ramp(&self, k: usize, p: DVec3) -> f64 {
        let (d, half) = (self.above(k, p), self.half[k]);
        if half <= 0.0 {
            return f64::from(d >= 0.0);
        }
        let depth = (p - self.centres[k]).dot(self.fronts[k]);
        let g = if self.front.1 > self.front.0 { smoothstep((depth - self.front.0) / (self.front.1 - self.front.0)) } else { 0.0 };
        let h = half + g * (self.front_half[k] - half).max(0.0);
        let u = (0.5 + 0.5 * d / h).clamp(0.0, 1.0);
        smoothstep(u) * (1.0 - g) + u * g
    }

    /// Signed distance of `p` above seam `k` (0-based: seam k is joint node k + 1).
    fn above(&self, k: usize, p: DVec3) -> f64 {
        (p - self.centres[k]).dot(self.normals[k])
    }

    /// The chain node whose slice holds `p` rigidly: the highest seam it is above (0 = `sacrum`).
    fn slice(&self, p: DVec3) -> usize {
        (0..self.centres.len()).rev().find(|&k| self.above(k, p) >= 0.0).map_or(0, |k| k + 1)
    }

    /// Weights of `p` over the chain nodes `0..=n`, summing to 1: node k gets `R_k − R_{k+1}` where
    /// `R_k` ramps from 0 to 1 across seam k ([`Seams::ramp`]; `R_0 = 1`, `R_{n+1} = 0`).
    fn weights(&self, p: DVec3, out: &mut Vec<(usize, f64)>) {
        out.clear();
        let n = self.centres.len();
        let ramp = |k: usize| -> f64 {
            if k == 0 {
                return 1.0;
            }
            if k > n {
                return 0.0;
            }
            self.ramp(k - 1, p)
        };
        let mut total = 0.0;
        let mut prev = ramp(0);
        for k in 0..=n {
            let next = ramp(k + 1);
            let w = (prev - next).max(0.0);
            if w > 1e-9 {
                out.push((k, w));
                total += w;
            }
            prev = next;
        }
        if total <= 0.0 {
            out.clear();
            out.push((self.slice(p), 1.0));
        } else {
            out.iter_mut().for_each(|x| x.1 /= total);
        }
    }
}

/// Binds `character` to `rig`'s vertebral chain, replacing the bones `spine` (indices into
/// `character.bones`, bottom to top) with it: [`place`], then [`Placement::skin`]. Errors
/// (one sentence naming the field) when the mesh's arrays disagree, an index is out of range, `spine`
/// is empty or a bone name collides with the chain.
pub fn bind(character: &Character, spine: &[usize], rig: &Rig, opts: &BindOptions) -> Result<Bound> {
    let placed = place(character, spine, rig, opts)?;
    let mesh = placed.skin(&character.mesh);
    Ok(Bound { skeleton: placed.skeleton, mesh, bone_nodes: placed.bone_nodes })
}

/// The chain placed in a character by [`place`]: the skeleton and the seams that split spine weights.
#[derive(Clone, Debug)]
pub struct Placement {
    /// As [`Bound::skeleton`]: the chain placed in the mesh, then every non-spine bone.
    pub skeleton: Skeleton,
    /// As [`Bound::bone_nodes`].
    pub bone_nodes: Vec<Option<usize>>,
    /// Per vertex of the character's mesh, the fraction of its weight on the spine bones (0..=1).
    pub spine_weight: Vec<f64>,
    seams: Seams,
}

impl Placement {
    /// The chain nodes (`0` = `sacrum`, `1..=n` the joints bottom to top) sharing a bind-space point
    /// `p` (metres), with weights summing to 1: the slice holding it, blended with its neighbour near a
    /// seam in smooth mode.
    pub fn split(&self, p: DVec3, out: &mut Vec<(usize, f64)>) {
        self.seams.weights(p, out);
    }

    /// The chain node whose slice holds `p` rigidly (what a bone hanging from the spine at `p` is
    /// re-parented onto).
    pub fn slice(&self, p: DVec3) -> usize {
        self.seams.slice(p)
    }

    /// The character's mesh (the one placed) with its weights on [`Placement::skeleton`]'s nodes: each
    /// vertex's spine share split over the chain's slices, its other weights on their bones' nodes, the
    /// four largest kept and renormalized.
    pub fn skin(&self, mesh: &SkinnedMesh) -> SkinnedMesh {
        let mut out = mesh.clone();
        let mut split = Vec::new();
        for i in 0..mesh.positions.len() {
            let mut inf: Vec<(usize, f64)> = Vec::with_capacity(8);
            let (j, w) = (mesh.joints[i], mesh.weights[i]);
            let total = f64::from(w.iter().sum::<f32>().max(1e-12));
            for k in 0..4 {
                if let Some(node) = self.bone_nodes[j[k] as usize].filter(|_| w[k] > 0.0) {
                    add(&mut inf, node, f64::from(w[k]) / total);
                }
            }
            if self.spine_weight[i] > 0.0 {
                self.split(mesh.positions[i].as_dvec3(), &mut split);
                for &(node, ws) in &split {
                    add(&mut inf, node, self.spine_weight[i] * ws);
                }
            }
            let (jj, ww) = quantize(&mut inf);
            out.joints[i] = jj;
            out.weights[i] = ww;
        }
        out
    }
}

/// Places `rig`'s vertebral chain in `character` in place of the bones `spine` (bottom to top): root
/// at the lowest spine bone (or `opts.sacrum_height`), tilted and moved in depth so the vertebral
/// bodies sit `opts.back_depth` in front of the back skin; every other bone becomes a node after
/// `head` with its world rest transform, re-parented onto the slice at its level when its parent was
/// a spine bone. Errors as [`bind`].
pub fn place(character: &Character, spine: &[usize], rig: &Rig, opts: &BindOptions) -> Result<Placement> {
    let mesh = &character.mesh;
    let bones = &character.bones;
    check_character(character, spine)?;
    let mut skel = Skeleton::from_rig(rig);
    let is_spine: Vec<bool> = (0..bones.len()).map(|b| spine.contains(&b)).collect();
    if let Some((i, b)) = bones.iter().enumerate().find(|(i, b)| !is_spine[*i] && skel.find(&b.name).is_some()) {
        return Err(bad(format!("bones[{i}] ({})", b.name), "has the name of a vertebral chain node; rename the bone"));
    }
    let spine_weight: Vec<f64> = mesh
        .joints
        .iter()
        .zip(&mesh.weights)
        .map(|(j, w)| {
            (0..4).filter(|&k| w[k] > 0.0 && is_spine[j[k] as usize]).map(|k| f64::from(w[k])).sum::<f64>() / f64::from(w.iter().sum::<f32>().max(1e-12))
        })
        .collect();

    // Root: at the lowest spine bone's head (or the given height), then moved in depth so that the
    // vertebral bodies sit `back_depth` in front of the back skin.
    let base = bones[spine[0]].rest.translation;
    let root_y = opts.sacrum_height.unwrap_or(base.y);
    skel.offsets[0] = DVec3::new(base.x, root_y, base.z);
    fit_chain(&mut skel, rig, mesh, &spine_weight, opts.back_depth)?;
    if let Some(ratio) = opts.lumbar_front {
        skel.offsets[0].z += lumbar_shift(&skel, rig, mesh, &spine_weight, ratio);
    }
    let rest = rig.rest_pose();
    let mut world = skel.pose_world(&rest);
    let n = skel.joint_count;
    if let Some(site) = opts.head_site {
        skel.offsets[n + 1] = world[n].inverse().transform_point3(site);
        world = skel.pose_world(&rest);
    }
    let seams = Seams::new(&skel, &world, opts);
    let bone_nodes = attach_bones(&mut skel, bones, &is_spine, world, &seams);
    Ok(Placement { skeleton: skel, bone_nodes, spine_weight, seams })
}

/// The errors of [`bind`] about the character itself: attribute arrays of different lengths, indices
/// or joints out of range, an empty or out-of-range `spine`, a parent listed after its child.
fn check_character(character: &Character, spine: &[usize]) -> Result<()> {
    let mesh = &character.mesh;
    let bones = &character.bones;
    let v = mesh.positions.len();
    if mesh.normals.len() != v || mesh.joints.len() != v || mesh.weights.len() != v || (!mesh.uvs.is_empty() && mesh.uvs.len() != v) {
        return Err(bad("mesh", "has attribute arrays of different lengths (positions, normals, uvs, joints, weights)"));
    }
    if let Some(i) = mesh.indices.iter().position(|&i| i as usize >= v) {
        return Err(bad(format!("mesh.indices[{i}]"), format!("is {} but the mesh has {v} vertices", mesh.indices[i])));
    }
    if spine.is_empty() {
        return Err(bad("spine", "is empty; name the character's spine bones, bottom to top"));
    }
    if let Some(&b) = spine.iter().find(|&&b| b >= bones.len()) {
        return Err(bad("spine", format!("names bone {b} but the character has {} bones", bones.len())));
    }
    for (i, b) in bones.iter().enumerate() {
        if b.parent.is_some_and(|p| p >= i) {
            return Err(bad(format!("bones[{i}] ({})", b.name), "has a parent that does not come before it; list parents first"));
        }
    }
    for (i, jw) in mesh.joints.iter().zip(&mesh.weights).enumerate() {
        if let Some(k) = (0..4).find(|&k| jw.1[k] > 0.0 && jw.0[k] as usize >= bones.len()) {
            return Err(bad(format!("mesh.joints[{i}][{k}]"), format!("is {} but the character has {} bones", jw.0[k], bones.len())));
        }
    }
    Ok(())
}

/// Tilt (about X, at the root) and depth of the chain whose root `skel.offsets[0]` is placed: the
/// residuals `back skin + back_depth − vertebral-body centre` over the vertebrae, fitted by a line in
/// height over four rounds, its slope turning the chain and its mean moving it; then the median
/// residual moves it. Errors when fewer than two vertebrae have back skin behind them.
fn fit_chain(skel: &mut Skeleton, rig: &Rig, mesh: &SkinnedMesh, spine_weight: &[f64], back_depth: f64) -> Result<()> {
    let rest = rig.rest_pose();
    for round in 0..5 {
        let world = skel.pose_world(&rest);
        let root = world[0].translation;
        let mut res: Vec<(f64, f64)> = Vec::new();
        for vtx in 0..rig.joints.len().saturating_sub(1) {
            let (node, local) = skel.vertebra_center(rig, vtx);
            let c = world[node].transform_point3(local);
            if let Some(back) = back_skin(mesh, spine_weight, c) {
                res.push((c.y - root.y, back + back_depth - c.z));
            }
        }
        if res.len() < 2 {
            return Err(bad("spine", "weights too few vertices near the chain's midline; check the spine bones and their weights"));
        }
        if round < 4 {
            let k = res.len() as f64;
            let (my, mr) = (res.iter().map(|r| r.0).sum::<f64>() / k, res.iter().map(|r| r.1).sum::<f64>() / k);
            let (sxy, sxx) = res.iter().fold((0.0, 0.0), |(a, b), r| (a + (r.0 - my) * (r.1 - mr), b + (r.0 - my).powi(2)));
            let slope = if sxx > 1e-12 { sxy / sxx } else { 0.0 };
            skel.root_rotation = DQuat::from_rotation_x(slope.atan()) * skel.root_rotation;
            skel.offsets[0].z += mr - slope * my;
        } else {
            let mut r: Vec<f64> = res.iter().map(|r| r.1).collect();
            r.sort_by(f64::total_cmp);
            skel.offsets[0].z += r[r.len() / 2];
        }
    }
    Ok(())
}

/// How far forward (metres, ≥ 0) the chain must move so that the belly lies at most `ratio` segment
/// lengths in front of every lumbar vertebral body (labels `L…`; the belly = the most anterior
/// spine-weighted vertex within 2 cm of the body's height and 5 cm of its side-to-side position).
fn lumbar_shift(skel: &Skeleton, rig: &Rig, mesh: &SkinnedMesh, spine_weight: &[f64], ratio: f64) -> f64 {
    let world = skel.pose_world(&rig.rest_pose());
    let mut shift: f64 = 0.0;
    for vtx in 0..rig.joints.len().saturating_sub(1) {
        if !rig.vertebrae[vtx].name.starts_with('L') {
            continue;
        }
        let (node, local) = skel.vertebra_center(rig, vtx);
        let c = world[node].transform_point3(local);
        // The vertebra lies between its joint (node + 1) and the one below (node).
        let segment = (world[node + 1].translation - world[node].translation).length();
        let cf = c.as_vec3();
        let front = mesh
            .positions
            .iter()
            .zip(spine_weight)
            .filter(|(p, s)| **s >= 0.5 && (p.y - cf.y).abs() < 0.02 && (p.x - cf.x).abs() < 0.05 && p.z > cf.z)
            .map(|(p, _)| f64::from(p.z))
            .max_by(f64::total_cmp);
        if let Some(front) = front {
            shift = shift.max(front - c.z - ratio * segment);
        }
    }
    shift
}

/// Appends every non-spine bone to `skel` as a node after `head` with its world rest transform
/// unchanged (`world` = the chain's rest transforms), parented onto the slice at its head when its
/// parent was a spine bone (or none); returns each bone's node (`None` for spine bones).
fn attach_bones(skel: &mut Skeleton, bones: &[Bone], is_spine: &[bool], world: Vec<DAffine3>, seams: &Seams) -> Vec<Option<usize>> {
    let mut bone_nodes: Vec<Option<usize>> = vec![None; bones.len()];
    let mut node_world = world;
    for (i, b) in bones.iter().enumerate() {
        if is_spine[i] {
            continue;
        }
        let parent = match b.parent {
            Some(p) if !is_spine[p] => bone_nodes[p].expect("parents come first"),
            _ => seams.slice(b.rest.translation),
        };
        let local = node_world[parent].inverse() * b.rest;
        let (_, rot, trans) = local.to_scale_rotation_translation();
        skel.names.push(b.name.clone());
        skel.parents.push(Some(parent));
        skel.offsets.push(trans);
        skel.extra_rotations.push(rot.normalize());
        node_world.push(node_world[parent] * DAffine3::from_rotation_translation(rot.normalize(), trans));
        bone_nodes[i] = Some(skel.names.len() - 1);
    }
    bone_nodes
}

fn add(inf: &mut Vec<(usize, f64)>, node: usize, w: f64) {
    match inf.iter_mut().find(|x| x.0 == node) {
        Some(x) => x.1 += w,
        None => inf.push((node, w)),
    }
}

/// The four largest influences, renormalized to sum to 1 in f32 (the largest takes the rounding).
fn quantize(inf: &mut [(usize, f64)]) -> ([u16; 4], [f32; 4]) {
    inf.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let top = &inf[..inf.len().min(4)];
    let total: f64 = top.iter().map(|x| x.1).sum();
    let mut j = [0u16; 4];
    let mut w = [0f32; 4];
    for (k, &(node, x)) in top.iter().enumerate() {
        j[k] = node as u16;
        w[k] = (x / total) as f32;
    }
    w[0] = 1.0 - w[1..].iter().sum::<f32>();
    (j, w)
}

/// The back skin's depth (z, metres) behind the point `c`: the most posterior spine-weighted vertex
/// within 2 cm of `c`'s height and 2 cm of its side-to-side position, or `None` if there is none.
fn back_skin(mesh: &SkinnedMesh, spine_weight: &[f64], c: DVec3) -> Option<f64> {
    let c = c.as_vec3();
    mesh.positions
        .iter()
        .zip(spine_weight)
        .filter(|(p, s)| **s >= 0.5 && (p.y - c.y).abs() < 0.02 && (p.x - c.x).abs() < 0.02 && p.z < c.z)
        .map(|(p, _)| f64::from(p.z))
        .min_by(f64::total_cmp)
}

/// World rest transform of a bone at `head` with axes aligned to the world (what the built-in body uses).
pub fn world_aligned(head: Vec3) -> DAffine3 {
    DAffine3::from_rotation_translation(DQuat::IDENTITY, head.as_dvec3())
}

/// Within this distance of a girdle's skin (metres) the skin rides the girdle wholly ([`slide_girdles`]).
pub const RIDE_PLATEAU: f64 = 0.02;

/// Below a girdle's skin, heights count this many times in the distance to it ([`slide_girdles`]): the
/// ride reaches across the chest and back farther than down the flank towards the waist.
pub const RIDE_BELOW: f32 = 2.0;

/// The exponent on the ride's smoothstep ([`slide_girdles`]): above 1 the slide fades faster away from
/// the girdle, so the flank's slices keep more of their own bend.
pub const RIDE_EXPONENT: f64 = 1.5;

/// Slides the chain share of the skin next to each limb girdle along the chain towards the girdle's
/// chain node, so the skin the girdle rests against moves with it: a girdle is a bone hanging from a
/// chain node strictly between `sacrum` and the top joint (the clavicles); its skin is the vertices
/// with half or more of their weight on it and on the upper half of its children (the upper arm, from
/// the shoulder to half way to the elbow; `bind_world` gives the bones' rest positions). With `d` the
/// distance (bind, metres; a point's height below counted [`RIDE_BELOW`] times) to the nearest such
/// vertex and `a = smoothstep(1 − max(0, d − RIDE_PLATEAU) / radius)^RIDE_EXPONENT`, each chain weight
/// on a node `k` below the girdle's node `g` moves to the place `k + a (g − k)` along the chain, shared
/// linearly between the two nodes either side (a jump straight onto `g` would blend vertebrae far
/// apart, and blended far-apart rotations shrink the torso in twists). Weights on limb bones and on
/// nodes from `g` up stay. Smooth skin only (a mesh bound in slices mode is left as it is).
pub fn slide_girdles(skel: &Skeleton, bind_world: &[DAffine3], mesh: &mut SkinnedMesh, radius: f64) {
    let (girdle, roots) = girdles(skel);
    if roots.is_empty() || radius <= 0.0 {
        return;
    }
    let n = skel.joint_count;
    for &(root, node) in &roots {
        let grid = PointGrid::new(girdle_skin(skel, bind_world, mesh, &girdle, root), radius + RIDE_PLATEAU, RIDE_BELOW);
        for i in 0..mesh.positions.len() {
            let (js, ws) = (mesh.joints[i], mesh.weights[i]);
            if !(0..4).any(|k| (js[k] as usize) < node && ws[k] > 0.0) {
                continue;
            }
            let a = smoothstep(1.0 - (grid.nearest(mesh.positions[i]) - RIDE_PLATEAU).max(0.0) / radius).powf(RIDE_EXPONENT);
            if a <= 0.0 {
                continue;
            }
            let mut inf: Vec<(usize, f64)> = Vec::with_capacity(8);
            for k in (0..4).filter(|&k| ws[k] > 0.0) {
                let (j, w) = (js[k] as usize, f64::from(ws[k]));
                if j > n || j >= node {
                    add(&mut inf, j, w);
                    continue;
                }
                let t = j as f64 + a * (node - j) as f64;
                let (lo, f) = (t.floor(), t - t.floor());
                add(&mut inf, lo as usize, w * (1.0 - f));
                if f > 0.0 {
                    add(&mut inf, lo as usize + 1, w * f);
                }
            }
            inf.retain(|x| x.1 > 0.0);
            let (jj, ww) = quantize(&mut inf);
            mesh.joints[i] = jj;
            mesh.weights[i] = ww;
        }
    }
}

/// Moves the chain share of the skin next to each limb girdle onto the girdle's chain node, so the
/// skin the girdle rests against moves with it: a girdle is a bone hanging from a chain node strictly
/// between `sacrum` and the top joint (the clavicles); its skin is the vertices with half or more of
/// their weight on it and on the upper half of its children (the upper arm, from the shoulder to
/// half way to the elbow; `bind_world` gives the bones' rest positions). A vertex at distance `d` (bind, metres) from
/// the nearest such vertex moves the fraction `smoothstep(1 − d / radius)` of its chain weights onto
/// the girdle's node. Smooth skin only (a mesh bound in slices mode is left as it is). A character's bind
/// ([`crate::bind_gltf`]) uses this; the built-in figure slides instead ([`slide_girdles`]).
pub fn ride_girdles(skel: &Skeleton, bind_world: &[DAffine3], mesh: &mut SkinnedMesh, radius: f64) {
    let (girdle, roots) = girdles(skel);
    if roots.is_empty() || radius <= 0.0 {
        return;
    }
    let n = skel.joint_count;
    for &(root, node) in &roots {
        let grid = PointGrid::new(girdle_skin(skel, bind_world, mesh, &girdle, root), radius, 1.0);
        for i in 0..mesh.positions.len() {
            let (js, ws) = (mesh.joints[i], mesh.weights[i]);
            let chain: f64 = (0..4).filter(|&k| js[k] as usize <= n && ws[k] > 0.0).map(|k| f64::from(ws[k])).sum();
            if chain <= 0.0 {
                continue;
            }
            let a = smoothstep(1.0 - grid.nearest(mesh.positions[i]) / radius);
            if a <= 0.0 {
                continue;
            }
            let mut inf: Vec<(usize, f64)> = Vec::with_capacity(5);
            for k in 0..4 {
                if ws[k] > 0.0 {
                    let j = js[k] as usize;
                    add(&mut inf, j, f64::from(ws[k]) * if j <= n { 1.0 - a } else { 1.0 });
                }
            }
            add(&mut inf, node, a * chain);
            inf.retain(|x| x.1 > 0.0);
            let (jj, ww) = quantize(&mut inf);
            mesh.joints[i] = jj;
            mesh.weights[i] = ww;
        }
    }
}

/// A limb girdle: its root bone's node and the chain node it hangs from.
type Girdle = (usize, usize);

/// The limb girdles of `skel`: per node, its girdle `(root, chain node)` when it is a girdle's root (a
/// bone hanging from a chain node strictly between `sacrum` and the top joint) or a child of one, and
/// the list of roots.
fn girdles(skel: &Skeleton) -> (Vec<Option<Girdle>>, Vec<Girdle>) {
    let n = skel.joint_count;
    let mut girdle: Vec<Option<Girdle>> = vec![None; skel.len()];
    for i in skel.extra_nodes() {
        match skel.parents[i] {
            Some(p) if p > 0 && p < n => girdle[i] = Some((i, p)),
            Some(p) if p > n => girdle[i] = girdle[p].filter(|&(root, _)| root == p),
            _ => {}
        }
    }
    let roots = skel.extra_nodes().filter_map(|i| girdle[i].filter(|g| g.0 == i)).collect();
    (girdle, roots)
}

/// The bind positions of the girdle `root`'s skin: vertices with half or more of their weight on it
/// and on its children, a child counting over the upper half of its bone only (an arm's elbow and
/// forearm hang beside the waist, which must not ride the thorax).
fn girdle_skin(skel: &Skeleton, world: &[DAffine3], mesh: &SkinnedMesh, girdle: &[Option<Girdle>], root: usize) -> Vec<Vec3> {
    let reach: Vec<Option<(DVec3, DVec3)>> = (0..skel.len())
        .map(|b| {
            let child = (b + 1..skel.len()).find(|&c| skel.parents[c] == Some(b))?;
            (b != root).then(|| (world[b].translation, world[child].translation))
        })
        .collect();
    let upto = 0.5;
    let mut out = Vec::new();
    for (i, (js, ws)) in mesh.joints.iter().zip(&mesh.weights).enumerate() {
        let p = mesh.positions[i].as_dvec3();
        let counts = |b: usize| girdle[b].is_some_and(|g| g.0 == root) && reach[b].is_none_or(|(h, e)| (p - h).dot(e - h) <= upto * (e - h).length_squared());
        let on: f32 = (0..4).filter(|&k| counts(js[k] as usize)).map(|k| ws[k]).sum();
        if on >= 0.5 {
            out.push(mesh.positions[i]);
        }
    }
    out
}

/// Points in a uniform grid of cubes of side `cell`, for the distance to the nearest one within `cell`,
/// a point's height below the grid's points counted `below` (≥ 1) times.
struct PointGrid {
    cell: f64,
    below: f32,
    /// The non-empty cells' coordinates, increasing (x, then y, then z); the points of `cells[c]` are
    /// `points[start[c]..start[c + 1]]`.
    cells: Vec<[i64; 3]>,
    start: Vec<usize>,
    points: Vec<Vec3>,
}

impl PointGrid {
    fn new(points: Vec<Vec3>, cell: f64, below: f32) -> PointGrid {
        let mut g = PointGrid { cell, below, cells: Vec::new(), start: vec![0], points: Vec::new() };
        let mut keyed: Vec<([i64; 3], Vec3)> = points.into_iter().map(|p| (g.key(p), p)).collect();
        keyed.sort_by_key(|e| e.0);
        for (k, p) in keyed {
            if g.cells.last() != Some(&k) {
                g.cells.push(k);
                g.start.push(g.points.len());
            }
            g.points.push(p);
            *g.start.last_mut().expect("one start per cell and the end") = g.points.len();
        }
        g
    }

    fn key(&self, p: Vec3) -> [i64; 3] {
        let k = |x: f32| (f64::from(x) / self.cell).floor() as i64;
        [k(p.x), k(p.y), k(p.z)]
    }

    /// Distance from `p` to the nearest point in its cell or the 26 around it (infinite if none; heights
    /// below counted `below` times), metres.
    fn nearest(&self, p: Vec3) -> f64 {
        let c = self.key(p);
        let mut d2 = f64::INFINITY;
        for dx in -1..=1 {
            for dy in -1..=1 {
                // The cells (x, y, z − 1 ..= z + 1) follow one another in `cells`.
                let (x, y) = (c[0].saturating_add(dx), c[1].saturating_add(dy));
                let from = self.cells.partition_point(|k| *k < [x, y, c[2].saturating_sub(1)]);
                for (cell, _) in self.cells[from..].iter().enumerate().take_while(|(_, k)| **k <= [x, y, c[2].saturating_add(1)]) {
                    for q in &self.points[self.start[from + cell]..self.start[from + cell + 1]] {
                        let mut d = *q - p;
                        if d.y > 0.0 {
                            d.y *= self.below;
                        }
                        d2 = d2.min(f64::from(d.length_squared()));
                    }
                }
            }
        }
        d2.sqrt()
    }
}
