//! What a writer turns into a file: the rig, its skeleton, the skinned torso, a static pose and any
//! number of baked animations. Writers (`export::*`) read this; the core never imports a writer.

pub use crate::clip::Animation;
use crate::corrective::{self, Morph};
use crate::error::{Error, FieldPath, Kind, Problem, Result, Source};
use crate::pose::Skeleton;
use crate::rig::{Angles, Rig};
use crate::torso::{SkinMode, TorsoMesh};

/// How far from the shoulder girdle's skin (the clavicles and the upper arms' upper half) the torso's
/// skin slides along the chain towards the girdle's vertebra, metres ([`crate::bind::slide_girdles`]).
pub const GIRDLE_RADIUS: f64 = 0.36;

/// Which body an asset carries on the vertebral chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BodyKind {
    /// The whole human figure: MakeHuman's CC0 body fitted to the rig ([`crate::body`]) and bound to
    /// the chain ([`crate::bind`]), with neck, skull and limb bones ([`crate::body::BONES`]) at rest.
    #[default]
    Figure,
    /// A parametric torso only, closed ([`crate::torso`]: superellipse sections), on the vertebral chain
    /// alone: the body of [`Asset::posed`] (`--body torso` is [`BodyKind::TorsoCut`]).
    Torso,
    /// The figure's torso only ([`crate::torso_cut`]): cut at the neck, shoulders and hips, each cut
    /// capped (a closed surface), on the vertebral chain alone.
    TorsoCut,
}

/// A complete asset ready for a writer.
#[derive(Clone, Debug)]
pub struct Asset {
    /// The rig the asset was built from.
    pub rig: Rig,
    /// Its skeleton (node order: `sacrum`, joints bottom to top, `head`, then any limb, neck and head
    /// bones the body adds).
    pub skeleton: Skeleton,
    /// The skinned torso, bound in the rest pose.
    pub torso: TorsoMesh,
    /// The static pose written as the nodes' transforms, degrees, rig order.
    pub pose: Vec<Angles>,
    /// Baked clips (possibly none).
    pub animations: Vec<Animation>,
    /// Morph targets of the torso (smooth skin only, and the cut torso [`BodyKind::TorsoCut`] in
    /// either skin; empty otherwise): the correctives, two per rig
    /// joint in rig order (see [`crate::corrective`]), then the relax shapes (see [`crate::relax`]), then, when the last is named
    /// [`breath::NAME`](crate::breath::NAME), the breathing shape. Their weights follow the pose (and
    /// the animations' breathing weights) via [`Asset::morph_weights`].
    pub morphs: Vec<Morph>,
}

/// The rest-pose body an asset carries, built once per rig, skin mode and body kind and shared by
/// every asset and clip made on it: the skeleton, the skinned mesh and its morphs (the correctives and
/// the breathing shape in smooth skin; none in slices). Building it is most of an asset's cost.
#[derive(Clone, Debug)]
pub struct Body {
    /// As [`Asset::skeleton`].
    pub skeleton: Skeleton,
    /// As [`Asset::torso`].
    pub torso: TorsoMesh,
    /// As [`Asset::morphs`].
    pub morphs: Vec<Morph>,
}

impl Body {
    /// The body of `kind` on `rig` skinned in `mode` ([`Asset::body`]), with the corrective and
    /// breathing morphs of smooth skin (and of the cut torso in either skin).
    pub fn build(rig: &Rig, mode: SkinMode, kind: BodyKind) -> Result<Body> {
        if kind == BodyKind::TorsoCut {
            // The morphs are fitted on the cut mesh still weighted to the figure's limb bones (which
            // deform it exactly as the chain nodes they hang from do, being at rest), so the arms'
            // stubs are not swollen; then the limb bones go. Its rigid slices carry them too: without
            // them the torso alone loses 6.4 % of its volume in the roll (the figure's limbs and head
            // dilute the same loss).
            let (figure, mesh) = Asset::body(rig, mode, BodyKind::Figure)?;
            let cut = crate::torso_cut::cut(&mesh, &torso_planes(&figure, rig, &mesh));
            let morphs = morphs(rig, SkinMode::Smooth, &figure, &cut, mode == SkinMode::Smooth);
            let (skeleton, torso) = crate::torso_cut::chain_only(&figure, &cut);
            return Ok(Body { skeleton, torso, morphs });
        }
        let (skeleton, torso) = Asset::body(rig, mode, kind)?;
        let morphs = morphs(rig, mode, &skeleton, &torso, true);
        Ok(Body { skeleton, torso, morphs })
    }

    /// The body a fraction `t` (0 to 1) of the way from `a` to `b`, two bodies of one rig and body kind
    /// at nearby statures or weights: positions, normals, morph offsets and bone offsets blend linearly,
    /// rotations spherically; each vertex's skin weights blend over both bodies' influences, the four
    /// largest kept and normalized; a relax shape only one body has blends with nothing. `t` = 0 gives
    /// `a` and 1 gives `b`, bit for bit. An error when the two differ in vertices, triangles, bones or the
    /// names of their correctives and breathing shape.
    pub fn between(a: &Body, b: &Body, t: f64) -> Result<Body> {
        let mismatch = |what: &str| {
            let text = format!("differs between the two bodies to blend ({what}); blend only bodies of one rig and body kind");
            Error::at(Source::Value("body"), what, Kind::Mismatch, text)
        };
        let (sa, sb, ma, mb) = (&a.skeleton, &b.skeleton, &a.torso, &b.torso);
        if sa.names != sb.names || sa.parents != sb.parents || sa.joint_count != sb.joint_count || sa.extra_rotations.len() != sb.extra_rotations.len() {
            return Err(mismatch("skeleton"));
        }
        if ma.positions.len() != mb.positions.len() || ma.indices != mb.indices || ma.uvs != mb.uvs {
            return Err(mismatch("torso"));
        }
        // The correctives and the breathing shape must match; the relax shapes may differ (a shape one
        // body lacks weighs nothing there).
        let fixed = |m: &[Morph]| m.iter().filter(|m| crate::relax::example_of(&m.name).is_none()).map(|m| m.name.clone()).collect::<Vec<_>>();
        if fixed(&a.morphs) != fixed(&b.morphs) {
            return Err(mismatch("morphs"));
        }
        if t <= 0.0 {
            return Ok(a.clone());
        }
        if t >= 1.0 {
            return Ok(b.clone());
        }
        let tf = t as f32;
        let skeleton = Skeleton {
            offsets: sa.offsets.iter().zip(&sb.offsets).map(|(p, q)| p.lerp(*q, t)).collect(),
            root_rotation: sa.root_rotation.slerp(sb.root_rotation, t),
            extra_rotations: sa.extra_rotations.iter().zip(&sb.extra_rotations).map(|(p, q)| p.slerp(*q, t)).collect(),
            ..sa.clone()
        };
        let (joints, weights) = (0..ma.positions.len()).map(|i| blend_influences((ma.joints[i], ma.weights[i]), (mb.joints[i], mb.weights[i]), tf)).unzip();
        let torso = TorsoMesh {
            positions: ma.positions.iter().zip(&mb.positions).map(|(p, q)| p.lerp(*q, tf)).collect(),
            normals: ma.normals.iter().zip(&mb.normals).map(|(p, q)| p.lerp(*q, tf).normalize_or(*p)).collect(),
            uvs: ma.uvs.clone(),
            indices: ma.indices.clone(),
            joints,
            weights,
        };
        let mut names: Vec<&str> = a.morphs.iter().map(|m| m.name.as_str()).collect();
        let relax_end = a
            .morphs
            .iter()
            .rposition(|m| crate::relax::example_of(&m.name).is_some())
            .map_or_else(|| a.morphs.iter().position(|m| m.name == crate::breath::NAME).unwrap_or(a.morphs.len()), |i| i + 1);
        let extra: Vec<&str> = b.morphs.iter().map(|m| m.name.as_str()).filter(|n| crate::relax::example_of(n).is_some() && !names.contains(n)).collect();
        names.splice(relax_end..relax_end, extra);
        let find =
            |body: &Body, n: &str| body.morphs.iter().find(|m| m.name == n).cloned().unwrap_or_else(|| Morph { name: n.to_string(), ..Morph::default() });
        let morphs = names.iter().map(|n| blend_morph(&find(a, n), &find(b, n), tf)).collect();
        Ok(Body { skeleton, torso, morphs })
    }
}

/// One vertex's skin influences `t` of the way from `a` to `b`: the weights of each node summed over
/// both, the four largest kept (ties to the lower node) and normalized to 1; unused slots node 0, weight 0.
fn blend_influences(a: ([u16; 4], [f32; 4]), b: ([u16; 4], [f32; 4]), t: f32) -> ([u16; 4], [f32; 4]) {
    let mut all: Vec<(u16, f32)> = Vec::with_capacity(8);
    for (joints, weights, f) in [(a.0, a.1, 1.0 - t), (b.0, b.1, t)] {
        for (j, w) in joints.into_iter().zip(weights).filter(|(_, w)| *w > 0.0) {
            match all.iter_mut().find(|(k, _)| *k == j) {
                Some(e) => e.1 += f * w,
                None => all.push((j, f * w)),
            }
        }
    }
    all.sort_by(|p, q| q.1.total_cmp(&p.1).then(p.0.cmp(&q.0)));
    all.truncate(4);
    let sum: f32 = all.iter().map(|e| e.1).sum();
    let (mut joints, mut weights) = ([0u16; 4], [0f32; 4]);
    for (k, (j, w)) in all.into_iter().enumerate() {
        joints[k] = j;
        weights[k] = w / sum;
    }
    (joints, weights)
}

/// The morph `t` of the way from `a` to `b` (one name): over the union of their vertices, a vertex
/// missing from one counting as offset 0 there.
fn blend_morph(a: &Morph, b: &Morph, t: f32) -> Morph {
    let (mut indices, mut offsets) = (Vec::with_capacity(a.indices.len().max(b.indices.len())), Vec::new());
    let (mut i, mut k) = (0, 0);
    while i < a.indices.len() || k < b.indices.len() {
        let (ia, ib) = (a.indices.get(i).copied().unwrap_or(u32::MAX), b.indices.get(k).copied().unwrap_or(u32::MAX));
        let v = ia.min(ib);
        let oa = if ia == v {
            i += 1;
            a.offsets[i - 1]
        } else {
            glam::Vec3::ZERO
        };
        let ob = if ib == v {
            k += 1;
            b.offsets[k - 1]
        } else {
            glam::Vec3::ZERO
        };
        indices.push(v);
        offsets.push(oa.lerp(ob, t));
    }
    Morph { name: a.name.clone(), indices, offsets }
}

/// The corrective and breathing morphs of smooth skin (none for slices), with the relax shapes when
/// `relax` (not on rigid slices, whose overlaps are the paper's by design).
fn morphs(rig: &Rig, mode: SkinMode, skeleton: &Skeleton, torso: &TorsoMesh, relax: bool) -> Vec<Morph> {
    if mode != SkinMode::Smooth {
        return Vec::new();
    }
    let mut morphs = corrective::build(rig, skeleton, torso);
    if relax {
        let shapes = crate::relax::build(rig, skeleton, torso, &morphs);
        morphs.extend(shapes);
    }
    morphs.extend(crate::breath::build(rig, skeleton, torso));
    morphs
}

/// The torso's cutting planes on the bound figure.
fn torso_planes(figure: &Skeleton, rig: &Rig, mesh: &TorsoMesh) -> Vec<crate::torso_cut::Plane> {
    crate::torso_cut::planes(figure, rig, mesh).expect("the figure has shoulder, hip and neck bones")
}

/// A pose fits `rig`: one finite angle triple per joint.
fn check_pose(rig: &Rig, pose: &[Angles]) -> Result<()> {
    if pose.len() != rig.joints.len() {
        return Err(Error::at(
            Source::Value("pose"),
            "joints",
            Kind::Mismatch,
            format!("has {} joints but rig `{}` has {}; give one angle triple per joint", pose.len(), rig.name, rig.joints.len()),
        ));
    }
    if let Some(j) = pose.iter().position(|a| !a.is_finite()) {
        let at = FieldPath::root().field("joints").index(j).label(&rig.joints[j].name);
        return Err(Error::at(Source::Value("pose"), at, Kind::NotFinite, "has a non-finite angle"));
    }
    Ok(())
}

impl Asset {
    /// The asset of `rig` in the static pose `pose` (degrees, rig order), with its parametric torso
    /// ([`BodyKind::Torso`]) skinned in `mode` and bound in the rest pose, and no animations. Errors when `pose` does not fit the rig
    /// (wrong length or a non-finite angle).
    pub fn posed(rig: Rig, pose: &[Angles], mode: SkinMode) -> Result<Asset> {
        Asset::with_body(rig, pose, mode, BodyKind::Torso)
    }

    /// [`Asset::posed`] with a choice of body: the whole figure (fitted to the rig, bound to its chain
    /// with the spine weights split into slices in `mode`) or the torso only. Smooth skin carries the
    /// corrective morphs ([`crate::corrective`]) either way.
    pub fn with_body(rig: Rig, pose: &[Angles], mode: SkinMode, body: BodyKind) -> Result<Asset> {
        check_pose(&rig, pose)?;
        let built = Body::build(&rig, mode, body)?;
        Asset::from_body(rig, pose, &built)
    }

    /// The asset of `rig` in the static pose `pose` (degrees, rig order) on a body built for that rig
    /// ([`Body::build`]; one body serves any number of assets and clips), with no animations. Errors
    /// when `pose` does not fit the rig or the body was built for a rig with another number of joints.
    pub fn from_body(rig: Rig, pose: &[Angles], body: &Body) -> Result<Asset> {
        check_pose(&rig, pose)?;
        if body.skeleton.joint_count != rig.joints.len() {
            let text = format!("has {} joints but rig `{}` has {}; build the body for this rig", body.skeleton.joint_count, rig.name, rig.joints.len());
            return Err(Error::at(Source::Value("body"), "skeleton", Kind::Mismatch, text));
        }
        let Body { skeleton, torso, morphs } = body.clone();
        Ok(Asset { rig, skeleton, torso, pose: pose.to_vec(), animations: Vec::new(), morphs })
    }

    /// The skeleton and skinned mesh of `body` on `rig` in the rest pose (no morphs): the bare chain
    /// with the torso, or the figure bound to the chain (its further bones after `head`).
    pub fn body(rig: &Rig, mode: SkinMode, body: BodyKind) -> Result<(Skeleton, TorsoMesh)> {
        Ok(match body {
            BodyKind::TorsoCut => {
                let (skel, mesh) = Asset::body(rig, mode, BodyKind::Figure)?;
                crate::torso_cut::chain_only(&skel, &crate::torso_cut::cut(&mesh, &torso_planes(&skel, rig, &mesh)))
            }
            BodyKind::Figure => {
                let fig = crate::body::Figure::build(rig);
                let opts = crate::bind::BindOptions {
                    mode,
                    sacrum_height: Some(rig.anthropometry.sacrum_height),
                    head_site: Some(fig.top),
                    ..crate::bind::BindOptions::for_rig(rig)
                };
                // A rig with cervical joints bends the neck too: the neck bone's weights join the spine's.
                let mut spine = fig.spine.clone();
                let top = rig.joints.first().and_then(|j| j.name.split('_').next()).and_then(crate::torso::vertebra_level);
                if top.is_some_and(|level| level < 7.0) {
                    spine.extend(fig.character.bones.iter().position(|b| b.name == "neck"));
                }
                let mut bound = crate::bind::bind(&fig.character, &spine, rig, &opts)?;
                if mode == SkinMode::Smooth {
                    let bind_world = bound.skeleton.pose_world(&rig.rest_pose());
                    crate::bind::slide_girdles(&bound.skeleton, &bind_world, &mut bound.mesh, GIRDLE_RADIUS);
                }
                (bound.skeleton, bound.mesh)
            }
            BodyKind::Torso => {
                let skeleton = Skeleton::from_rig(rig);
                let torso = TorsoMesh::build(rig, &skeleton, mode);
                (skeleton, torso)
            }
        })
    }

    /// Whether the last morph is the breathing shape.
    pub fn has_breath(&self) -> bool {
        self.morphs.last().is_some_and(|m| m.name == crate::breath::NAME)
    }

    /// The morph weights of a pose (degrees, rig order), one per [`Asset::morphs`] entry (the breathing
    /// shape at 0: the built body); empty when the asset has no morphs.
    pub fn morph_weights(&self, pose: &[Angles]) -> Vec<f32> {
        self.weights_with(|| corrective::weights(&self.rig, pose), crate::relax::sums(pose), 0.0)
    }

    /// The morph weights of key `k` of `anim`: the correctives from its joint rotations, the relax shapes
    /// from its target sums, the breathing shape from its breathing weight (0 when it has none).
    pub fn animation_morph_weights(&self, anim: &Animation, k: usize) -> Vec<f32> {
        // The key's target sums (the rotations' own sums within 0.01°), or the rotations' sums without one.
        let at = anim.targets.get(k).map_or_else(
            || crate::relax::sums(&anim.frame(k).iter().map(|q| crate::pose::rotation_angles(q.as_dquat())).collect::<Vec<_>>()),
            |t| [t.flexion, t.axial, t.lateral],
        );
        self.weights_with(|| corrective::weights_of_rotations(&self.rig, anim.frame(k)), at, anim.breath.get(k).copied().unwrap_or(0.0))
    }

    /// The weights of the correctives, then of the relax shapes at a pose of sums `at` (degrees), then
    /// the breathing weight `breath` (when the asset has the shape).
    fn weights_with(&self, correctives: impl FnOnce() -> Vec<f32>, at: [f64; 3], breath: f32) -> Vec<f32> {
        let breathing = self.has_breath();
        let mut w = if self.morphs.len() > usize::from(breathing) { correctives() } else { Vec::new() };
        let examples: Vec<[f64; 3]> = self.morphs.iter().filter_map(|m| crate::relax::example_of(&m.name)).collect();
        w.extend(crate::relax::weights(crate::relax::sums(&self.rig.rest_pose()), at, &examples));
        if breathing {
            w.push(breath);
        }
        w
    }

    /// Checks everything a writer relies on (both writers call it before writing anything): the skeleton
    /// fits the rig, the pose and every animation key are finite and sized to the rig, the torso's
    /// attributes agree in length with valid triangles, skin joints and weights, and the morphs fit the
    /// torso and the weights the pose gives. `dest` names the output in the error, which lists the
    /// first problem of each kind.
    pub fn validate(&self, dest: impl Into<Source>) -> Result<()> {
        let n = self.skeleton.joint_count;
        let mut out = Vec::new();
        let skel = &self.skeleton;
        let extra = skel.len().saturating_sub(n + 2);
        if self.rig.joints.len() != n
            || skel.len() < n + 2
            || skel.extra_rotations.len() != extra
            || skel.parents.len() != skel.len()
            || skel.offsets.len() != skel.len()
        {
            let text = format!("has {} nodes for {} rig joints; build it with Skeleton::from_rig (or crate::bind)", skel.len(), self.rig.joints.len());
            out.push(Problem::new("skeleton", Kind::Mismatch, text));
            return Error::check(dest, out);
        }
        // Extra bones hang from an earlier node other than `head` and never take a chain node's name.
        for i in skel.extra_nodes() {
            let at = FieldPath::root().field("skeleton").field("names").index(i).label(&skel.names[i]);
            if !skel.parents[i].is_some_and(|p| p < i && p != skel.head()) {
                out.push(Problem::new(at.clone(), Kind::Order, "must hang from an earlier node other than `head`"));
            }
            if skel.names[..=skel.head()].iter().any(|c| c.eq_ignore_ascii_case(&skel.names[i])) {
                out.push(Problem::new(at, Kind::Form, "has the name of a vertebral chain node; rename the bone"));
            }
        }
        if !out.is_empty() {
            return Error::check(dest, out);
        }
        if self.pose.len() != n {
            out.push(Problem::new("pose", Kind::Mismatch, format!("has {} joints but rig `{}` has {n}", self.pose.len(), self.rig.name)));
        } else if let Some(j) = self.pose.iter().position(|a| !a.is_finite()) {
            out.push(Problem::new(FieldPath::root().field("pose").index(j), Kind::NotFinite, "has a non-finite angle"));
        }
        self.check_torso(&mut out);
        self.check_morphs(&mut out);
        for (a, anim) in self.animations.iter().enumerate() {
            check_animation(&FieldPath::root().field("animations").index(a).label(&anim.name), anim, n, &self.rig.name, &mut out);
        }
        Error::check(dest, out)
    }

    /// The torso: attribute arrays of one length, a triangle list over them, finite positions, non-zero
    /// normals, non-negative weights with a positive sum on skin joints (`sacrum` and the rig joints).
    fn check_torso(&self, out: &mut Vec<Problem>) {
        let t = &self.torso;
        let at = FieldPath::root().field("torso");
        let v = t.positions.len();
        if t.normals.len() != v || t.joints.len() != v || t.weights.len() != v || (!t.uvs.is_empty() && t.uvs.len() != v) {
            let text = format!(
                "has {v} positions but {} normals, {} joint sets, {} weight sets, {} UVs",
                t.normals.len(),
                t.joints.len(),
                t.weights.len(),
                t.uvs.len()
            );
            return out.push(Problem::new(at, Kind::Mismatch, text));
        }
        if (v > 0 && t.indices.is_empty()) || !t.indices.len().is_multiple_of(3) {
            let text = format!("has {} entries; a triangle list needs a positive multiple of 3", t.indices.len());
            out.push(Problem::new(at.field("indices"), Kind::Mismatch, text));
        }
        if let Some(i) = t.indices.iter().position(|&i| i as usize >= v) {
            let text = format!("is {} but the mesh has {v} vertices", t.indices[i]);
            out.push(Problem::new(at.field("indices").index(i), Kind::OutOfRange, text));
        }
        if let Some(i) = t.positions.iter().position(|p| !p.is_finite()) {
            out.push(Problem::new(at.field("positions").index(i), Kind::NotFinite, "is not finite"));
        }
        if let Some(i) = t.normals.iter().position(|p| !p.is_finite() || p.length_squared() < 1e-12) {
            out.push(Problem::new(at.field("normals").index(i), Kind::NotFinite, "is zero or not finite"));
        }
        if let Some(i) = t.weights.iter().position(|w| w.iter().any(|x| !x.is_finite() || *x < 0.0) || w.iter().sum::<f32>() <= 1e-6) {
            out.push(Problem::new(at.field("weights").index(i), Kind::OutOfRange, "must be non-negative with a positive sum"));
        }
        if let Some(i) = t.uvs.iter().position(|uv| !uv.iter().all(|x| x.is_finite())) {
            out.push(Problem::new(at.field("uvs").index(i), Kind::NotFinite, "is not finite"));
        }
        let (nodes, head) = (self.skeleton.len(), self.skeleton.head());
        let bad = |j: u16, w: f32| w > 0.0 && (j as usize >= nodes || j as usize == head);
        if let Some((i, k)) = t.joints.iter().zip(&t.weights).enumerate().find_map(|(i, (js, ws))| (0..4).find(|&k| bad(js[k], ws[k])).map(|k| (i, k))) {
            let text = format!("is {} but only the skeleton's {nodes} nodes other than `head` (node {head}) carry skin", t.joints[i][k]);
            out.push(Problem::new(at.field("joints").index(i).index(k), Kind::OutOfRange, text));
        }
    }

    /// The morphs: only with a torso, one per weight the pose gives, each with one finite offset per
    /// strictly increasing vertex index.
    fn check_morphs(&self, out: &mut Vec<Problem>) {
        if self.morphs.is_empty() {
            return;
        }
        let v = self.torso.positions.len();
        if v == 0 {
            return out.push(Problem::new("morphs", Kind::Mismatch, "are given for an asset without a torso mesh"));
        }
        let weights = self.morph_weights(&self.pose).len();
        if weights != self.morphs.len() {
            let text = format!("holds {} morphs but the rig's poses give {weights} weights; build them with corrective::build", self.morphs.len());
            out.push(Problem::new("morphs", Kind::Mismatch, text));
        }
        for (k, mo) in self.morphs.iter().enumerate() {
            let at = FieldPath::root().field("morphs").index(k).label(&mo.name);
            if mo.indices.is_empty() || mo.indices.len() != mo.offsets.len() {
                let text = format!("has {} indices and {} offsets; give one offset per index, at least one", mo.indices.len(), mo.offsets.len());
                out.push(Problem::new(at.clone(), Kind::Mismatch, text));
            }
            if let Some(i) = mo.indices.iter().position(|&i| i as usize >= v) {
                out.push(Problem::new(at.field("indices").index(i), Kind::OutOfRange, format!("is not one of the torso's {v} vertices")));
            } else if mo.indices.windows(2).any(|p| p[0] >= p[1]) {
                out.push(Problem::new(at.field("indices"), Kind::Order, "must increase strictly"));
            }
            if let Some(i) = mo.offsets.iter().position(|o| !o.is_finite()) {
                out.push(Problem::new(at.field("offsets").index(i), Kind::NotFinite, "is not finite"));
            }
        }
    }
}

/// One animation at `at`: keys, a positive rate, `n` finite unit rotations per key, finite targets.
fn check_animation(at: &FieldPath, anim: &Animation, n: usize, rig: &str, out: &mut Vec<Problem>) {
    let f = anim.frames();
    if f == 0 {
        return out.push(Problem::new(at.clone(), Kind::Missing, "has no keys"));
    }
    if anim.fps == 0 {
        out.push(Problem::new(at.field("fps"), Kind::OutOfRange, "is 0; give a positive frame rate"));
    }
    if anim.joints != n || anim.rotations.len() != f * n {
        let text = format!("holds {} rotations of {} joints for {f} keys; rig `{rig}` needs {n} joints per key", anim.rotations.len(), anim.joints);
        return out.push(Problem::new(at.field("rotations"), Kind::Mismatch, text));
    }
    if let Some(i) = anim.rotations.iter().position(|q| !q.is_finite() || q.length_squared() < 0.25) {
        out.push(Problem::new(at.field("rotations").index(i), Kind::NotFinite, "is not a finite unit quaternion"));
    }
    if let Some(k) = anim.targets.iter().position(|t| !t.is_finite()) {
        out.push(Problem::new(at.field("targets").index(k), Kind::NotFinite, "is not finite"));
    }
    if !anim.breath.is_empty() && anim.breath.len() != f {
        out.push(Problem::new(at.field("breath"), Kind::Mismatch, format!("holds {} weights for {f} keys; give one per key or none", anim.breath.len())));
    } else if let Some(k) = anim.breath.iter().position(|b| !(b.is_finite() && (0.0..=1.0).contains(b))) {
        out.push(Problem::new(at.field("breath").index(k), Kind::OutOfRange, "must be a weight from 0 to 1"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blended_influences_keep_the_four_largest_and_sum_to_one() {
        let a = ([1, 2, 3, 4], [0.4, 0.3, 0.2, 0.1]);
        let b = ([5, 1, 0, 0], [0.6, 0.4, 0.0, 0.0]);
        let (j, w) = blend_influences(a, b, 0.5);
        // Node 1: 0.2 + 0.2, node 5: 0.3, node 2: 0.15, node 3: 0.1; node 4 (0.05) is dropped.
        assert_eq!(j, [1, 5, 2, 3]);
        let sum: f32 = [0.4, 0.3, 0.15, 0.1].iter().sum();
        for (got, want) in w.iter().zip([0.4, 0.3, 0.15, 0.1]) {
            assert!((got - want / sum).abs() < 1e-6, "{w:?}");
        }
    }

    #[test]
    fn key_weights_without_targets_come_from_the_rotations() {
        let rig = Rig::resolve("adult-average").unwrap();
        let asset = Asset::with_body(rig.clone(), &rig.rest_pose(), SkinMode::Smooth, BodyKind::TorsoCut).unwrap();
        assert!(asset.morphs.iter().any(|m| crate::relax::example_of(&m.name).is_some()), "the torso carries relax shapes");
        let mut anim = crate::clip::bake(&rig, &crate::clip::Clip::builtin("circle").unwrap(), 30, crate::clip::Length::Cycles(1), &mut |_, _| {}).unwrap();
        let with: Vec<Vec<f32>> = (0..anim.frames()).map(|k| asset.animation_morph_weights(&anim, k)).collect();
        anim.targets.clear();
        for (k, w) in with.iter().enumerate() {
            let without = asset.animation_morph_weights(&anim, k);
            assert_eq!(without.len(), w.len());
            assert!(without.iter().zip(w).all(|(a, b)| (a - b).abs() < 1e-3), "key {k}");
        }
    }

    #[test]
    fn a_blended_morph_covers_both_vertex_sets() {
        let a = Morph { name: "m".into(), indices: vec![1, 4], offsets: vec![glam::Vec3::X, glam::Vec3::Y] };
        let b = Morph { name: "m".into(), indices: vec![2, 4], offsets: vec![glam::Vec3::Z, glam::Vec3::X] };
        let m = blend_morph(&a, &b, 0.25);
        assert_eq!(m.indices, [1, 2, 4]);
        assert_eq!(m.offsets, [glam::Vec3::X * 0.75, glam::Vec3::Z * 0.25, glam::Vec3::new(0.25, 0.75, 0.0)]);
    }

    #[test]
    fn bodies_that_differ_in_layout_do_not_blend() {
        let rig = Rig::resolve("female-5").unwrap();
        let a = Body::build(&rig, SkinMode::Smooth, BodyKind::Torso).unwrap();
        let mut b = a.clone();
        b.morphs.pop();
        let e = Body::between(&a, &b, 0.5).unwrap_err().to_string();
        assert!(e.contains("morphs") && e.contains("one rig and body kind"), "{e}");
        // A relax shape only one body has blends with nothing, in its place before the breathing shape.
        let mut c = a.clone();
        let at = c.morphs.len() - usize::from(c.morphs.last().is_some_and(|m| m.name == crate::breath::NAME));
        c.morphs.insert(at, Morph { name: "relax_p1_p2_p3".into(), indices: vec![3], offsets: vec![glam::Vec3::X] });
        let m = Body::between(&c, &a, 0.25).unwrap().morphs;
        let names: Vec<&str> = m.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, c.morphs.iter().map(|m| m.name.as_str()).collect::<Vec<_>>());
        assert_eq!(m[at].offsets, [glam::Vec3::X * 0.75]);
        assert_eq!(Body::between(&a, &c, 0.25).unwrap().morphs[at].offsets, [glam::Vec3::X * 0.25]);
        let same = Body::between(&a, &a, 0.5).unwrap();
        assert_eq!(same.torso.indices, a.torso.indices);
        let worst = same.torso.positions.iter().zip(&a.torso.positions).map(|(p, q)| (*p - *q).length()).fold(0.0f32, f32::max);
        assert!(worst < 1e-6, "{worst}");
    }
}
