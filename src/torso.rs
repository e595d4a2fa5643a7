//! The torso (the paper's "Design for a new torso"): one contoured slice per vertebra on the spine, a
//! shoulder/neck cap on the top joint and a pelvis cap on the sacrum, skinned to the skeleton either as
//! one closed surface ([`SkinMode::Smooth`], at most two influences, weights summing to 1) or as the
//! paper's rigid, overlapping rings ([`SkinMode::Slices`]). Sections are two-sided superellipses sized from
//! the rig's anthropometry; the shape table, the weights and the volume analysis are in docs/design/body.md
//! ("Torso").

use glam::{DAffine3, DVec3, Vec3};

use crate::pose::Skeleton;
use crate::rig::{Anthropometry, Rig};

/// How the slices are skinned.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SkinMode {
    /// Separate overlapping rings, one per vertebra, each bound rigidly to it (the paper's construction).
    Slices,
    /// One closed manifold surface with weights blended across neighbouring slices.
    #[default]
    Smooth,
}

/// A skinned triangle mesh in the bind (rest) pose, world space, metres. It is a stack of rings, each
/// horizontal (constant y) in the bind pose, plus pole vertices closing the ends (see [`Tube`],
/// [`TorsoMesh::from_tubes`]): in smooth mode one tube bottom to top, in slices mode one per piece.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TorsoMesh {
    /// Vertex positions in the bind pose.
    pub positions: Vec<Vec3>,
    /// Unit vertex normals in the bind pose.
    pub normals: Vec<Vec3>,
    /// Texture coordinates per vertex (glTF convention: origin top left), or empty when the mesh has none.
    pub uvs: Vec<[f32; 2]>,
    /// Triangle list, counter-clockwise seen from outside.
    pub indices: Vec<u32>,
    /// Up to four skeleton node indices per vertex (`sacrum` = 0, joints bottom to top, then any extra
    /// bones; never `head`).
    pub joints: Vec<[u16; 4]>,
    /// Weights matching `joints`, summing to 1, unused slots 0.
    pub weights: Vec<[f32; 4]>,
}

/// Shape and skinning options of [`TorsoMesh::build_with`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TorsoOptions {
    /// Skinning mode.
    pub mode: SkinMode,
    /// Vertices around each ring (clamped to 8..=256).
    pub around: usize,
    /// Slices mode: how far each slice reaches past its joint into the neighbour, as a fraction of the
    /// neighbour's height (0 = slices just touch).
    pub overlap: f64,
    /// Slices mode: the scale of the section at a slice's open end, relative to the body (1 = no taper).
    pub taper: f64,
}

impl Default for TorsoOptions {
    fn default() -> Self {
        TorsoOptions { mode: SkinMode::Smooth, around: 32, overlap: 0.7, taper: 0.4 }
    }
}

impl TorsoOptions {
    /// The default options with another mode.
    pub fn with_mode(mode: SkinMode) -> Self {
        TorsoOptions { mode, ..TorsoOptions::default() }
    }
}

/// A horizontal cross-section of the body, relative to the spinal line, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Section {
    /// Half-breadth (x).
    pub a: f64,
    /// Half-depth (z).
    pub b: f64,
    /// How far the section's centre lies in front of (+Z) the spinal line: `b − back`.
    pub c: f64,
    /// Superellipse exponent of the front half.
    pub p_front: f64,
    /// Superellipse exponent of the back half.
    pub p_back: f64,
}

impl Section {
    fn new(breadth: f64, depth: f64, back: f64, p_front: f64, p_back: f64) -> Section {
        Section { a: breadth / 2.0, b: depth / 2.0, c: depth / 2.0 - back, p_front, p_back }
    }

    /// Full breadth, metres.
    pub fn breadth(&self) -> f64 {
        2.0 * self.a
    }

    /// Full depth, metres.
    pub fn depth(&self) -> f64 {
        2.0 * self.b
    }

    /// Distance from the spinal line back to the back surface, metres.
    pub fn back(&self) -> f64 {
        self.b - self.c
    }

    fn lerp(&self, o: &Section, t: f64) -> Section {
        let l = |x: f64, y: f64| x + (y - x) * t;
        Section { a: l(self.a, o.a), b: l(self.b, o.b), c: l(self.c, o.c), p_front: l(self.p_front, o.p_front), p_back: l(self.p_back, o.p_back) }
    }

    /// The same section scaled about its centre (breadth and depth times `s`).
    fn scaled(&self, s: f64) -> Section {
        Section { a: self.a * s, b: self.b * s, ..*self }
    }

    /// The ring point at parameter `theta` (radians) relative to the section's centre, in (x, z).
    pub fn point(&self, theta: f64) -> (f64, f64) {
        let (s, c) = theta.sin_cos();
        let p = if s >= 0.0 { self.p_front } else { self.p_back };
        let e = 2.0 / p;
        (self.a * c.signum() * c.abs().powf(e), self.b * s.signum() * s.abs().powf(e))
    }

    /// `|x/a|^p + |z/b|^p` of a point relative to the centre (1 on the curve, < 1 inside).
    pub fn implicit(&self, x: f64, z: f64) -> f64 {
        let p = if z >= 0.0 { self.p_front } else { self.p_back };
        (x / self.a).abs().powf(p) + (z / self.b).abs().powf(p)
    }
}

/// Level of the neck key section.
pub const NECK_LEVEL: f64 = 6.5;
/// Level of the shoulder key section.
pub const SHOULDER_LEVEL: f64 = 7.5;
/// Level of the chest key section.
pub const CHEST_LEVEL: f64 = 11.5;
/// Level of the waist key section.
pub const WAIST_LEVEL: f64 = 22.0;
/// Level of the hip key section.
pub const HIP_LEVEL: f64 = 28.0;

/// The shoulder's rounding in the top cap: (fraction of the slope's rise, fraction of the way from the
/// top section to the neck section), so the side leaves the shoulder vertically and meets the neck
/// nearly horizontally.
const SHOULDER_CURVE: [(f64, f64); 6] = [(0.1, 0.03), (0.22, 0.12), (0.38, 0.32), (0.56, 0.57), (0.76, 0.82), (1.0, 1.0)];

/// The level of a vertebra label along the column: `C k → k`, `T k → 7 + k`, `L k → 19 + k`,
/// `S k → 24 + k`; `None` for anything else.
pub fn vertebra_level(label: &str) -> Option<f64> {
    let mut chars = label.chars();
    let region = chars.next()?;
    let k: f64 = chars.as_str().parse::<u32>().ok()?.into();
    match region {
        'C' => Some(k),
        'T' => Some(7.0 + k),
        'L' => Some(19.0 + k),
        'S' => Some(24.0 + k),
        _ => None,
    }
}

fn key_sections(an: &Anthropometry) -> [(f64, Section); 5] {
    let bd = an.back_depth;
    [
        (NECK_LEVEL, Section::new(0.31 * an.shoulder_breadth, 0.48 * an.chest_depth, 0.75 * bd, 2.0, 2.0)),
        (SHOULDER_LEVEL, Section::new(an.shoulder_breadth, 0.68 * an.chest_depth, bd, 2.8, 3.4)),
        (CHEST_LEVEL, Section::new(an.chest_breadth, an.chest_depth, bd, 2.3, 3.0)),
        (WAIST_LEVEL, Section::new(an.waist_breadth, an.waist_depth, bd, 2.2, 2.6)),
        (HIP_LEVEL, Section::new(an.hip_breadth, an.hip_depth, 1.3 * bd, 2.4, 2.4)),
    ]
}

fn smoothstep(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// The body's section at a level (see the module docs): smoothstep interpolation between the key
/// sections, clamped outside them.
pub fn section_at_level(an: &Anthropometry, level: f64) -> Section {
    let keys = key_sections(an);
    if level <= keys[0].0 {
        return keys[0].1;
    }
    for w in keys.windows(2) {
        let (l0, s0) = w[0];
        let (l1, s1) = w[1];
        if level <= l1 {
            return s0.lerp(&s1, smoothstep((level - l0) / (l1 - l0)));
        }
    }
    keys[4].1
}

/// Piecewise-linear interpolation of `(x, y)` knots sorted by `x`, clamped at the ends.
fn interp(knots: &[(f64, f64)], x: f64) -> f64 {
    if x <= knots[0].0 {
        return knots[0].1;
    }
    for w in knots.windows(2) {
        if x <= w[1].0 {
            let t = (x - w[0].0) / (w[1].0 - w[0].0).max(1e-12);
            return w[0].1 + (w[1].1 - w[0].1) * t;
        }
    }
    knots[knots.len() - 1].1
}

/// A knot of a cap: distance from its seam (metres, ≥ 0) and the section there.
type CapKnot = (f64, Section);

fn cap_section(knots: &[CapKnot], r: f64) -> Section {
    if r <= knots[0].0 {
        return knots[0].1;
    }
    for w in knots.windows(2) {
        if r <= w[1].0 {
            let t = (r - w[0].0) / (w[1].0 - w[0].0).max(1e-12);
            return w[0].1.lerp(&w[1].1, t);
        }
    }
    knots[knots.len() - 1].1
}

/// The body of a rig in its bind pose: joint heights, spinal line, sections, caps.
struct Body {
    /// Number of rig joints.
    n: usize,
    /// Height (world y, bind pose) of each joint's node, rig order (descending).
    ys: Vec<f64>,
    /// `(height, level)` knots of the joints, ascending height.
    levels: Vec<(f64, f64)>,
    /// Spinal line knots, ascending height.
    spine: Vec<DVec3>,
    /// Direction of the spinal line above the top knot.
    top_dir: DVec3,
    /// Anthropometry.
    an: Anthropometry,
    /// Top cap knots (rise above `ys[0]`), last one before the pole.
    top_knots: Vec<CapKnot>,
    /// Rise of the top pole above `ys[0]`.
    top_pole: f64,
    /// Pelvis knots (drop below `ys[n - 1]`).
    bottom_knots: Vec<CapKnot>,
    /// Drop of the bottom pole below `ys[n - 1]`.
    bottom_pole: f64,
}

impl Body {
    fn new(rig: &Rig, skel: &Skeleton, bind: &[DAffine3]) -> Body {
        let n = rig.joints.len();
        let an = rig.anthropometry.clone();
        let h = an.stature;
        let mut ys: Vec<f64> = (0..n).map(|j| bind[skel.node_of_joint(j)].translation.y).collect();
        // Heights strictly descending from the top joint (guards against rigs curled past horizontal).
        for j in (0..n - 1).rev() {
            ys[j] = ys[j].max(ys[j + 1] + 1e-4);
        }
        let vlevel = |v: usize| vertebra_level(&rig.vertebrae[v].name).unwrap_or(8.0 + v as f64);
        let mut levels: Vec<(f64, f64)> = (0..n).map(|j| (ys[j], if j + 1 < n { vlevel(j) - 0.5 } else { vlevel(n - 2) + 0.5 })).collect();
        levels.reverse();
        // Spinal line: the vertebral-body centres, extended to the lowest and the top joint.
        let centre = |v: usize| {
            let (node, local) = skel.vertebra_center(rig, v);
            (bind[node].transform_point3(local), local.z)
        };
        let (_, low_z) = centre(n - 2);
        let (_, top_z) = centre(0);
        let bottom_node = skel.node_of_joint(n - 1);
        let top_node = skel.node_of_joint(0);
        let mut spine = vec![bind[bottom_node].transform_point3(DVec3::new(0.0, 0.0, low_z))];
        spine[0].y = ys[n - 1];
        for v in (0..n - 1).rev() {
            let c = centre(v).0;
            let last = spine[spine.len() - 1];
            if c.y > last.y + 1e-6 && c.y < ys[v] {
                spine.push(c);
            }
        }
        let mut top = bind[top_node].transform_point3(DVec3::new(0.0, 0.0, top_z));
        top.y = ys[0];
        spine.push(top);
        let mut top_dir = bind[top_node].matrix3 * glam::DMat3::IDENTITY.y_axis;
        if top_dir.y < 0.5 {
            top_dir = DVec3::Y;
        }

        // Top cap: shoulder slope (when the top is above the neck key), neck stub, dome.
        let top_level = levels[n - 1].1;
        let sec = |l: f64| section_at_level(&an, l);
        let sigma = ((top_level - NECK_LEVEL) / (SHOULDER_LEVEL - NECK_LEVEL)).clamp(0.0, 1.0);
        let top = sec(top_level);
        let neck = sec(top_level.min(NECK_LEVEL));
        let mut top_knots = vec![(0.0, top)];
        let slope = 0.055 * h * sigma;
        if sigma > 0.0 {
            for (rise, g) in SHOULDER_CURVE {
                top_knots.push((rise * slope, top.lerp(&neck, g)));
            }
        }
        let stub = 0.05 * h * (0.2 + 0.8 * ((top_level - 0.5) / 7.0).clamp(0.0, 1.0));
        top_knots.push((slope + stub, neck));
        top_knots.push((slope + stub + 0.007 * h, neck.scaled(0.75)));
        let top_pole = slope + stub + 0.012 * h;

        // Pelvis: widening to the hip key, then closing under the buttocks.
        let bottom_level = levels[0].1;
        // One level per lowest-slice height, as in the column above, so the profile's rate carries on.
        let to_hip = (HIP_LEVEL - bottom_level).max(0.0);
        let d_hip = (to_hip * (ys[n - 2] - ys[n - 1])).clamp(0.04 * h, 0.09 * h);
        let mut bottom_knots = vec![(0.0, sec(bottom_level))];
        for f in [1.0 / 3.0, 2.0 / 3.0, 1.0] {
            bottom_knots.push((f * d_hip, sec(bottom_level + f * to_hip)));
        }
        let hip = bottom_knots[bottom_knots.len() - 1].1;
        bottom_knots.push((d_hip + 0.025 * h, hip.scaled(0.93)));
        bottom_knots.push((d_hip + 0.04 * h, hip.scaled(0.75)));
        bottom_knots.push((d_hip + 0.048 * h, hip.scaled(0.45)));
        let bottom_pole = d_hip + 0.053 * h;

        Body { n, ys, levels, spine, top_dir, an, top_knots, top_pole, bottom_knots, bottom_pole }
    }

    /// Height of slice `v` (between joints `v + 1` and `v`), metres.
    fn slice_height(&self, v: usize) -> f64 {
        self.ys[v] - self.ys[v + 1]
    }

    fn top_y(&self) -> f64 {
        self.ys[0]
    }

    fn bottom_y(&self) -> f64 {
        self.ys[self.n - 1]
    }

    /// The spinal line at height `y` (vertical below the lowest joint, along the top node's axis above
    /// the top joint).
    fn spine_at(&self, y: f64) -> DVec3 {
        let first = self.spine[0];
        let last = self.spine[self.spine.len() - 1];
        if y <= first.y {
            return DVec3::new(first.x, y, first.z);
        }
        if y >= last.y {
            return last + self.top_dir * ((y - last.y) / self.top_dir.y);
        }
        for w in self.spine.windows(2) {
            if y <= w[1].y {
                let t = (y - w[0].y) / (w[1].y - w[0].y).max(1e-12);
                return w[0].lerp(w[1], t);
            }
        }
        last
    }

    /// The body's section at height `y` (bind pose, world), in any region.
    fn section_at(&self, y: f64) -> Section {
        if y > self.top_y() {
            cap_section(&self.top_knots, y - self.top_y())
        } else if y < self.bottom_y() {
            cap_section(&self.bottom_knots, self.bottom_y() - y)
        } else {
            section_at_level(&self.an, interp(&self.levels, y))
        }
    }

    /// The section's centre at height `y`.
    fn centre_at(&self, y: f64, sec: &Section) -> DVec3 {
        let s = self.spine_at(y);
        DVec3::new(s.x, y, s.z + sec.c)
    }

    /// A ring of `around` points at height `y`, the body's section scaled by `scale` about its centre.
    /// In an overlap band reaching down past the joint at height `seam`, the section is the smaller
    /// (by `a · b`) of the body's at `y` and at the seam, so that the band never widens into a broader
    /// neighbour below (a neck slice into the shoulders, the waist into the hips).
    fn ring(&self, y: f64, scale: f64, seam: Option<f64>, around: usize) -> Vec<DVec3> {
        let mut sec = self.section_at(y);
        if let Some(seam) = seam {
            let at_seam = self.section_at(seam);
            if seam > y && at_seam.a * at_seam.b < sec.a * sec.b {
                sec = at_seam;
            }
        }
        let sec = sec.scaled(scale);
        let c = self.centre_at(y, &sec);
        (0..around)
            .map(|k| {
                let (x, z) = sec.point(std::f64::consts::TAU * k as f64 / around as f64);
                DVec3::new(c.x + x, y, c.z + z)
            })
            .collect()
    }

    fn top_pole_point(&self) -> DVec3 {
        let y = self.top_y() + self.top_pole;
        let sec = self.top_knots[self.top_knots.len() - 1].1;
        self.centre_at(y, &sec)
    }

    fn bottom_pole_point(&self) -> DVec3 {
        let y = self.bottom_y() - self.bottom_pole;
        let sec = self.bottom_knots[self.bottom_knots.len() - 1].1;
        self.centre_at(y, &sec)
    }

    /// Blended (smooth-mode) influences at height `y`: the tent weights of the module docs.
    fn influences_at(&self, y: f64) -> Influences {
        let n = self.n;
        if y >= self.top_y() {
            let w = (0.5 + (y - self.top_y()) / self.slice_height(0)).min(1.0);
            return pair(n, w, n - 1);
        }
        if y <= self.bottom_y() {
            let w = (0.5 + (self.bottom_y() - y) / self.slice_height(n - 2)).min(1.0);
            return pair(0, w, 1);
        }
        let v = (0..n - 1).find(|&v| y >= self.ys[v + 1]).unwrap_or(n - 2);
        let t = ((y - self.ys[v + 1]) / self.slice_height(v)).clamp(0.0, 1.0);
        let own = n - (v + 1);
        let w = 0.5 + t.min(1.0 - t);
        if t < 0.5 { pair(own, w, own - 1) } else { pair(own, w, own + 1) }
    }
}

/// A slices-mode ring: height, scale about the centre, and the seam it is a band of (if any).
type Band = (f64, f64, Option<f64>);

/// A slices-mode overlap band: (fraction of its length from the joint, fraction of the taper `1 − taper`
/// applied there).
const BAND_PROFILE: [(f64, f64); 3] = [(0.5, 0.05), (0.8, 0.25), (1.0, 1.0)];

/// Node indices with weights (f64, summing to 1).
pub type Influences = Vec<(usize, f64)>;

fn pair(a: usize, wa: f64, b: usize) -> Influences {
    if wa >= 1.0 - 1e-9 { vec![(a, 1.0)] } else { vec![(a, wa), (b, 1.0 - wa)] }
}

/// A stack of horizontal rings (bind pose, world, metres) with optional poles closing its ends: one
/// slice (slices mode) or the whole torso (smooth mode).
#[derive(Clone, Debug, PartialEq)]
pub struct Tube {
    /// Rings bottom to top, each horizontal (constant y) and of the same length, ordered by increasing
    /// parameter `θ` (from +X towards +Z).
    pub rings: Vec<Vec<DVec3>>,
    /// The skinning influences of each ring's vertices.
    pub ring_influences: Vec<Influences>,
    /// The bottom pole and its influences, if the bottom is closed.
    pub bottom_pole: Option<(DVec3, Influences)>,
    /// The top pole and its influences, if the top is closed.
    pub top_pole: Option<(DVec3, Influences)>,
}

impl Tube {
    /// The single node the whole tube is bound to, if it is rigid.
    pub fn rigid_node(&self) -> Option<usize> {
        let first = self.ring_influences.first()?.first()?.0;
        let rigid = |i: &Influences| i.len() == 1 && i[0].0 == first;
        (self.ring_influences.iter().all(rigid) && self.bottom_pole.iter().all(|(_, i)| rigid(i)) && self.top_pole.iter().all(|(_, i)| rigid(i)))
            .then_some(first)
    }

    /// Lowest and highest ring heights (open ends or poles), metres.
    fn y_range(&self) -> (f64, f64) {
        let lo = self.bottom_pole.as_ref().map_or(self.rings[0][0].y, |p| p.0.y);
        let hi = self.top_pole.as_ref().map_or(self.rings[self.rings.len() - 1][0].y, |p| p.0.y);
        (lo, hi)
    }

    /// Signed clearance (metres, positive inside) of a point in the tube's bind frame to the tube's
    /// solid: the triangulated surface with flat lids on its open ends. Inside the height range it is
    /// the 2-D distance to the exact cross-section polygon of the triangle strip at that height
    /// (limited by the vertical distance to an open end); outside it is minus the distance to the
    /// nearest end's lid.
    pub fn clearance(&self, q: DVec3) -> f64 {
        let (lo, hi) = self.y_range();
        // Outside the height range: minus the distance to the nearest end's lid (or pole).
        if q.y < lo || q.y > hi {
            let y = q.y.clamp(lo, hi);
            let dv = (q.y - y).abs();
            let dh = self.section_clearance(DVec3::new(q.x, y, q.z)).min(0.0);
            return -(dv * dv + dh * dh).sqrt();
        }
        let mut d = self.section_clearance(q);
        if self.bottom_pole.is_none() {
            d = d.min(q.y - lo);
        }
        if self.top_pole.is_none() {
            d = d.min(hi - q.y);
        }
        d
    }

    /// Signed 2-D clearance of `q` to the exact cross-section polygon of the triangle strip at `q.y`
    /// (within the height range), positive inside.
    fn section_clearance(&self, q: DVec3) -> f64 {
        let m = self.rings[0].len();
        let pole_ring = |p: DVec3| vec![p; m];
        let mut stack: Vec<std::borrow::Cow<[DVec3]>> = Vec::with_capacity(self.rings.len() + 2);
        if let Some((p, _)) = &self.bottom_pole {
            stack.push(pole_ring(*p).into());
        }
        stack.extend(self.rings.iter().map(|r| std::borrow::Cow::Borrowed(r.as_slice())));
        if let Some((p, _)) = &self.top_pole {
            stack.push(pole_ring(*p).into());
        }
        let i = (0..stack.len() - 1).find(|&i| q.y <= stack[i + 1][0].y).unwrap_or(stack.len() - 2);
        let (a, b) = (&stack[i], &stack[i + 1]);
        let s = ((q.y - a[0].y) / (b[0].y - a[0].y).max(1e-12)).clamp(0.0, 1.0);
        // Cross-section of the strip: per quad, the points on edges A_k–B_k and A_k–B_{k+1}.
        let mut poly = Vec::with_capacity(2 * m);
        for k in 0..m {
            let k1 = (k + 1) % m;
            poly.push(a[k].lerp(b[k], s));
            poly.push(a[k].lerp(b[k1], s));
        }
        polygon_clearance(&poly, q)
    }
}

/// Signed 2-D (x, z) distance of `q` to a closed polygon, positive inside (even-odd rule).
fn polygon_clearance(poly: &[DVec3], q: DVec3) -> f64 {
    let mut inside = false;
    let mut dmin = f64::INFINITY;
    let n = poly.len();
    for i in 0..n {
        let (p0, p1) = (poly[i], poly[(i + 1) % n]);
        let (x0, z0, x1, z1) = (p0.x, p0.z, p1.x, p1.z);
        if (z0 > q.z) != (z1 > q.z) {
            let x = x0 + (q.z - z0) / (z1 - z0) * (x1 - x0);
            if q.x < x {
                inside = !inside;
            }
        }
        let (ex, ez) = (x1 - x0, z1 - z0);
        let len2 = ex * ex + ez * ez;
        let t = if len2 > 0.0 { (((q.x - x0) * ex + (q.z - z0) * ez) / len2).clamp(0.0, 1.0) } else { 0.0 };
        let (dx, dz) = (q.x - (x0 + t * ex), q.z - (z0 + t * ez));
        dmin = dmin.min((dx * dx + dz * dz).sqrt());
    }
    if inside { dmin } else { -dmin }
}

/// Builds the tubes of a torso in the bind pose (rest pose) of `skel`: one closed tube in smooth mode,
/// one rigid tube per piece in slices mode (pelvis on `sacrum`, then vertebrae bottom to top, then the
/// top cap on the top joint's node).
pub fn tubes(rig: &Rig, skel: &Skeleton, opts: &TorsoOptions) -> Vec<Tube> {
    let bind = skel.pose_world(&rig.rest_pose());
    let body = Body::new(rig, skel, &bind);
    let m = opts.around.clamp(8, 256);
    let n = body.n;
    match opts.mode {
        SkinMode::Smooth => {
            let mut ys = Vec::new();
            for (d, _) in body.bottom_knots.iter().skip(1).rev() {
                ys.push(body.bottom_y() - d);
            }
            for v in (0..n - 1).rev() {
                for t in [0.0, 1.0 / 3.0, 2.0 / 3.0] {
                    ys.push(body.ys[v + 1] + t * body.slice_height(v));
                }
            }
            ys.push(body.top_y());
            for (r, _) in body.top_knots.iter().skip(1) {
                ys.push(body.top_y() + r);
            }
            let rings = ys.iter().map(|&y| body.ring(y, 1.0, None, m)).collect();
            let ring_influences = ys.iter().map(|&y| body.influences_at(y)).collect();
            vec![Tube {
                rings,
                ring_influences,
                bottom_pole: Some((body.bottom_pole_point(), vec![(0, 1.0)])),
                top_pole: Some((body.top_pole_point(), vec![(n, 1.0)])),
            }]
        }
        SkinMode::Slices => {
            let f = opts.overlap.max(0.0);
            let s_end = opts.taper.clamp(0.05, 1.0);
            let rigid = |node: usize, ys: &[Band], bottom: Option<DVec3>, top: Option<DVec3>| Tube {
                rings: ys.iter().map(|&(y, s, seam)| body.ring(y, s, seam, m)).collect(),
                ring_influences: vec![vec![(node, 1.0)]; ys.len()],
                bottom_pole: bottom.map(|p| (p, vec![(node, 1.0)])),
                top_pole: top.map(|p| (p, vec![(node, 1.0)])),
            };
            // Overlap band of length `e` past the joint at `y0`, listed bottom to top: upward if `up`.
            // The scale stays near 1 over the band's first half (what bending exposes) and drops to
            // `s_end` at its end (what must stay inside the neighbour).
            let band = |y0: f64, e: f64, up: bool| -> Vec<Band> {
                if e <= 0.0 {
                    return vec![];
                }
                let mut rings: Vec<Band> =
                    BAND_PROFILE.iter().map(|&(u, k)| (if up { y0 + u * e } else { y0 - u * e }, 1.0 - k * (1.0 - s_end), Some(y0))).collect();
                if !up {
                    rings.reverse();
                }
                rings
            };
            let mut out = Vec::with_capacity(n + 1);
            // Pelvis on the sacrum, reaching up into the lowest vertebra.
            let mut ys: Vec<Band> = body.bottom_knots.iter().skip(1).rev().map(|(d, _)| (body.bottom_y() - d, 1.0, None)).collect();
            ys.push((body.bottom_y(), 1.0, None));
            ys.extend(band(body.bottom_y(), f * body.slice_height(n - 2), true));
            out.push(rigid(0, &ys, Some(body.bottom_pole_point()), None));
            // The vertebrae, bottom to top.
            for v in (0..n - 1).rev() {
                let below = if v < n - 2 { body.slice_height(v + 1) } else { body.slice_height(v) };
                let above = if v >= 1 { body.slice_height(v - 1) } else { body.slice_height(v) };
                let (y0, y1) = (body.ys[v + 1], body.ys[v]);
                let mut ys = band(y0, f * below, false);
                for t in [0.0, 0.5, 1.0] {
                    ys.push((y0 + t * (y1 - y0), 1.0, None));
                }
                ys.extend(band(y1, f * above, true));
                out.push(rigid(n - (v + 1), &ys, None, None));
            }
            // The top cap on the top joint's node, reaching down into the highest vertebra.
            let mut ys = band(body.top_y(), f * body.slice_height(0), false);
            ys.push((body.top_y(), 1.0, None));
            ys.extend(body.top_knots.iter().skip(1).map(|(r, _)| (body.top_y() + r, 1.0, None)));
            out.push(rigid(n, &ys, None, Some(body.top_pole_point())));
            out
        }
    }
}

/// Quantizes influences to at most four `(node, weight)` slots in f32, the largest weight taking the
/// rounding so that the four sum to 1 within 1e-6; unused slots are `(0, 0)`.
fn quantize(inf: &Influences) -> ([u16; 4], [f32; 4]) {
    let mut v: Vec<(usize, f64)> = inf.iter().copied().filter(|&(_, w)| w > 0.0).collect();
    v.sort_by(|a, b| b.1.total_cmp(&a.1));
    v.truncate(4);
    let total: f64 = v.iter().map(|x| x.1).sum();
    let mut joints = [0u16; 4];
    let mut weights = [0f32; 4];
    for (k, &(node, w)) in v.iter().enumerate() {
        joints[k] = node as u16;
        weights[k] = (w / total) as f32;
    }
    weights[0] = 1.0 - weights[1..].iter().sum::<f32>();
    (joints, weights)
}

impl TorsoMesh {
    /// Builds the torso of `rig` on `skeleton` in `mode` with the default options, bound in the rig's
    /// rest pose (`skeleton.pose_world(&rig.rest_pose())`), world space, metres.
    pub fn build(rig: &Rig, skeleton: &Skeleton, mode: SkinMode) -> TorsoMesh {
        TorsoMesh::build_with(rig, skeleton, &TorsoOptions::with_mode(mode))
    }

    /// Builds the torso with explicit options (see [`TorsoOptions`]).
    pub fn build_with(rig: &Rig, skeleton: &Skeleton, opts: &TorsoOptions) -> TorsoMesh {
        TorsoMesh::from_tubes(&tubes(rig, skeleton, opts))
    }

    /// Triangulates tubes into one mesh: quads between consecutive rings split along `A_k–B_{k+1}`,
    /// fans to the poles, wound counter-clockwise seen from outside; normals are the normalized sums of
    /// the adjacent faces' area vectors.
    pub fn from_tubes(tubes: &[Tube]) -> TorsoMesh {
        let mut mesh = TorsoMesh::default();
        let mut pos: Vec<DVec3> = Vec::new();
        for tube in tubes {
            let m = tube.rings.first().map_or(0, |r| r.len());
            let push = |mesh: &mut TorsoMesh, pos: &mut Vec<DVec3>, p: DVec3, inf: &Influences| {
                let (j, w) = quantize(inf);
                pos.push(p);
                mesh.joints.push(j);
                mesh.weights.push(w);
                (pos.len() - 1) as u32
            };
            let bottom = tube.bottom_pole.as_ref().map(|(p, i)| push(&mut mesh, &mut pos, *p, i));
            let mut starts = Vec::with_capacity(tube.rings.len());
            for (ring, inf) in tube.rings.iter().zip(&tube.ring_influences) {
                let start = pos.len() as u32;
                for &p in ring {
                    push(&mut mesh, &mut pos, p, inf);
                }
                starts.push(start);
            }
            let top = tube.top_pole.as_ref().map(|(p, i)| push(&mut mesh, &mut pos, *p, i));
            let m32 = m as u32;
            let at = |start: u32, k: usize| start + (k as u32 % m32);
            if let (Some(b), Some(&s)) = (bottom, starts.first()) {
                for k in 0..m {
                    mesh.indices.extend([at(s, k), at(s, k + 1), b]);
                }
            }
            for w in starts.windows(2) {
                let (a, b) = (w[0], w[1]);
                for k in 0..m {
                    mesh.indices.extend([at(a, k), at(b, k + 1), at(a, k + 1)]);
                    mesh.indices.extend([at(a, k), at(b, k), at(b, k + 1)]);
                }
            }
            if let (Some(t), Some(&s)) = (top, starts.last()) {
                for k in 0..m {
                    mesh.indices.extend([at(s, k), t, at(s, k + 1)]);
                }
            }
        }
        let mut normals = vec![DVec3::ZERO; pos.len()];
        for tri in mesh.indices.chunks_exact(3) {
            let [a, b, c] = [tri[0], tri[1], tri[2]].map(|i| pos[i as usize]);
            let area = (b - a).cross(c - a);
            for &i in tri {
                normals[i as usize] += area;
            }
        }
        mesh.normals = normals.iter().map(|v| v.normalize_or(DVec3::Y).as_vec3()).collect();
        mesh.positions = pos.iter().map(|p| p.as_vec3()).collect();
        mesh
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }
}

/// Linear blend skinning: every vertex moved by `Σ wᵢ · pose_world[jᵢ] · bind_world[jᵢ]⁻¹`, giving
/// world positions in metres. `bind_world` and `pose_world` are the skeleton's node transforms
/// (`Skeleton::pose_world`) in the bind (rest) pose and the target pose.
pub fn skin(mesh: &TorsoMesh, bind_world: &[DAffine3], pose_world: &[DAffine3]) -> Vec<Vec3> {
    skin_positions(mesh, &mesh.positions, bind_world, pose_world)
}

/// [`skin`] of other bind-space positions (one per vertex of `mesh`, e.g. with morphs applied) on the
/// mesh's joints and weights.
pub fn skin_positions(mesh: &TorsoMesh, positions: &[Vec3], bind_world: &[DAffine3], pose_world: &[DAffine3]) -> Vec<Vec3> {
    let skinning: Vec<DAffine3> = bind_world.iter().zip(pose_world).map(|(b, p)| *p * b.inverse()).collect();
    positions
        .iter()
        .zip(mesh.joints.iter().zip(&mesh.weights))
        .map(|(p, (j, w))| {
            let p = p.as_dvec3();
            let mut out = DVec3::ZERO;
            for k in 0..4 {
                if w[k] != 0.0 {
                    out += f64::from(w[k]) * skinning[j[k] as usize].transform_point3(p);
                }
            }
            out.as_vec3()
        })
        .collect()
}

pub use crate::meshcheck::volume;

/// Which end of a slice.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum End {
    /// The lower open end.
    Bottom,
    /// The upper open end.
    Top,
}

/// The result of [`coverage`]: the worst-covered sample of any slice's open end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coverage {
    /// The smallest clearance (metres) by which an open-end sample lies inside another slice's solid;
    /// negative means a gap shows.
    pub margin: f64,
    /// Index (into the tubes) of the slice whose end it is.
    pub tube: usize,
    /// Which of its ends.
    pub end: End,
}

/// How many slices on either side [`coverage`] looks at for a cover.
pub const NEIGHBOURS: usize = 3;

/// The slices mode's gap criterion at a pose: every open end ring of every slice (its vertices and
/// edge midpoints, posed rigidly with the slice's node) must lie strictly inside the solid of one of the
/// [`NEIGHBOURS`] slices on either side, posed likewise (clearance by [`Tube::clearance`]). An open boundary hidden inside another solid
/// cannot show a hole. Returns the worst sample; tubes must be rigid (slices mode), `bind_world` and
/// `pose_world` are node transforms as in [`skin`].
pub fn coverage(tubes: &[Tube], bind_world: &[DAffine3], pose_world: &[DAffine3]) -> Coverage {
    let nodes: Vec<usize> = tubes.iter().map(|t| t.rigid_node().unwrap_or(0)).collect();
    // Pose of each tube relative to its bind: world_posed = motion · world_bind.
    let motion: Vec<DAffine3> = nodes.iter().map(|&n| pose_world[n] * bind_world[n].inverse()).collect();
    let mut worst = Coverage { margin: f64::INFINITY, tube: 0, end: End::Bottom };
    for (k, tube) in tubes.iter().enumerate() {
        let mut ends = Vec::new();
        if tube.bottom_pole.is_none() {
            ends.push((End::Bottom, &tube.rings[0]));
        }
        if tube.top_pole.is_none() {
            ends.push((End::Top, &tube.rings[tube.rings.len() - 1]));
        }
        for (end, ring) in ends {
            let m = ring.len();
            for i in 0..2 * m {
                let p = if i % 2 == 0 { ring[i / 2] } else { ring[i / 2].lerp(ring[(i / 2 + 1) % m], 0.5) };
                let posed = motion[k].transform_point3(p);
                let best = tubes
                    .iter()
                    .enumerate()
                    .filter(|&(o, _)| o != k && o.abs_diff(k) <= NEIGHBOURS)
                    .map(|(o, other)| other.clearance(motion[o].inverse().transform_point3(posed)))
                    .fold(f64::NEG_INFINITY, f64::max);
                if best < worst.margin {
                    worst = Coverage { margin: best, tube: k, end };
                }
            }
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn superellipse_points_lie_on_the_curve() {
        let sec = Section::new(0.4, 0.2, 0.07, 2.6, 3.3);
        for k in 0..64 {
            let (x, z) = sec.point(std::f64::consts::TAU * k as f64 / 64.0);
            assert!((sec.implicit(x, z) - 1.0).abs() < 1e-9, "k {k}: {}", sec.implicit(x, z));
        }
        // Extremes: breadth and depth, the back `back` behind the spine.
        assert_eq!(sec.point(0.0), (0.2, 0.0));
        assert!((sec.point(std::f64::consts::FRAC_PI_2).1 - 0.1).abs() < 1e-12);
        assert!((sec.c - sec.b + 0.07).abs() < 1e-12 && (sec.back() - 0.07).abs() < 1e-12);
        assert!((sec.breadth() - 0.4).abs() < 1e-12 && (sec.depth() - 0.2).abs() < 1e-12);
    }

    #[test]
    fn profile_hits_the_keys_and_stays_between_them() {
        let an = Rig::default_rig().anthropometry;
        let keys = key_sections(&an);
        for (level, sec) in keys {
            let s = section_at_level(&an, level);
            let d = [s.a - sec.a, s.b - sec.b, s.c - sec.c, s.p_front - sec.p_front, s.p_back - sec.p_back];
            assert!(d.iter().all(|x| x.abs() < 1e-12), "level {level}: {s:?} vs {sec:?}");
        }
        assert_eq!(section_at_level(&an, 0.0), keys[0].1);
        assert_eq!(section_at_level(&an, 40.0), keys[4].1);
        assert!((section_at_level(&an, CHEST_LEVEL).breadth() - an.chest_breadth).abs() < 1e-12);
        assert!((section_at_level(&an, WAIST_LEVEL).depth() - an.waist_depth).abs() < 1e-12);
        // Smoothstep never overshoots: between two keys every field lies between the keys' values.
        for w in keys.windows(2) {
            for i in 0..=20 {
                let l = w[0].0 + (w[1].0 - w[0].0) * i as f64 / 20.0;
                let s = section_at_level(&an, l);
                let within = |v: f64, a: f64, b: f64| v >= a.min(b) - 1e-12 && v <= a.max(b) + 1e-12;
                assert!(within(s.a, w[0].1.a, w[1].1.a) && within(s.b, w[0].1.b, w[1].1.b), "level {l}");
            }
        }
        assert_eq!(smoothstep(0.0), 0.0);
        assert_eq!(smoothstep(1.0), 1.0);
        assert_eq!(smoothstep(0.5), 0.5);
    }

    #[test]
    fn vertebra_levels() {
        assert_eq!(vertebra_level("C1"), Some(1.0));
        assert_eq!(vertebra_level("T1"), Some(8.0));
        assert_eq!(vertebra_level("T12"), Some(19.0));
        assert_eq!(vertebra_level("L5"), Some(24.0));
        assert_eq!(vertebra_level("S1"), Some(25.0));
        assert_eq!(vertebra_level("X3"), None);
        assert_eq!(vertebra_level("T"), None);
    }

    #[test]
    fn quantized_weights_sum_to_one() {
        for w in [0.5, 1.0 / 3.0, 0.8333333333333334, 0.1, 0.999_999_9] {
            let (j, q) = quantize(&vec![(3, w), (4, 1.0 - w)]);
            assert_eq!((j[2], j[3], q[2], q[3]), (0, 0, 0.0, 0.0));
            assert!((q.iter().sum::<f32>() - 1.0).abs() <= 1e-7, "{w}: {q:?}");
        }
        let (j, q) = quantize(&vec![(7, 1.0)]);
        assert_eq!((j, q), ([7, 0, 0, 0], [1.0, 0.0, 0.0, 0.0]));
        let (_, q) = quantize(&vec![(1, 0.1), (2, 0.2), (3, 0.3), (4, 0.25), (5, 0.15)]);
        assert!((q.iter().sum::<f32>() - 1.0).abs() <= 1e-7, "five influences truncated to four: {q:?}");
    }

    #[test]
    fn tent_weights_interpolate_between_vertebra_centres() {
        let rig = Rig::default_rig();
        let skel = Skeleton::from_rig(&rig);
        let body = Body::new(&rig, &skel, &skel.pose_world(&rig.rest_pose()));
        let n = body.n;
        for v in 0..n - 1 {
            let (y0, h) = (body.ys[v + 1], body.slice_height(v));
            let own = n - (v + 1);
            assert_eq!(body.influences_at(y0 + h / 2.0), vec![(own, 1.0)], "centre of slice {v}");
            let mut seam = body.influences_at(y0);
            seam.sort_by_key(|x| x.0);
            assert_eq!(seam, vec![(own - 1, 0.5), (own, 0.5)], "seam below slice {v}");
            let third = body.influences_at(y0 + h / 3.0);
            assert_eq!(third[0].0, own);
            assert!((third[0].1 - 5.0 / 6.0).abs() < 1e-12);
        }
        assert_eq!(body.influences_at(body.top_y() + 1.0), vec![(n, 1.0)]);
        assert_eq!(body.influences_at(body.bottom_y() - 1.0), vec![(0, 1.0)]);
    }

    #[test]
    fn clearance_of_an_open_and_a_capped_tube() {
        // A square tube of half-width 1 from y = 0 to y = 2, open at both ends.
        let ring = |y: f64| -> Vec<DVec3> { [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)].iter().map(|&(x, z)| DVec3::new(x, y, z)).collect() };
        let tube = Tube { rings: vec![ring(0.0), ring(2.0)], ring_influences: vec![vec![(0, 1.0)]; 2], bottom_pole: None, top_pole: None };
        assert!((tube.clearance(DVec3::new(0.0, 1.0, 0.0)) - 1.0).abs() < 1e-12, "centre: 1 from the sides");
        assert!((tube.clearance(DVec3::new(0.0, 1.9, 0.0)) - 0.1).abs() < 1e-12, "near the open top: 0.1 from its lid");
        assert!((tube.clearance(DVec3::new(0.5, 1.0, 0.0)) - 0.5).abs() < 1e-12);
        assert!((tube.clearance(DVec3::new(1.5, 1.0, 0.0)) + 0.5).abs() < 1e-12, "outside the side");
        assert!((tube.clearance(DVec3::new(0.0, 2.3, 0.0)) + 0.3).abs() < 1e-12, "above the lid");
        // Above and beside the lid: the distance to the lid's edge, not just the height.
        assert!((tube.clearance(DVec3::new(1.4, 2.3, 0.0)) + 0.5).abs() < 1e-12, "diagonal to the lid's edge");
        // Closed by a pole at the top: the solid is a pyramid there.
        let capped = Tube { top_pole: Some((DVec3::new(0.0, 3.0, 0.0), vec![(0, 1.0)])), ..tube.clone() };
        assert!((capped.clearance(DVec3::new(0.0, 2.5, 0.0)) - 0.5).abs() < 1e-12, "half way up the pyramid");
        assert!(capped.clearance(DVec3::new(0.9, 2.5, 0.0)) < 0.0, "outside the pyramid's slope");
        assert_eq!(tube.rigid_node(), Some(0));
    }

    #[test]
    fn volume_of_a_unit_cube_and_clearance_of_a_square() {
        let p: Vec<Vec3> = (0..8).map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32)).collect();
        // Faces wound counter-clockwise seen from outside.
        let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let idx: Vec<u32> = quads.iter().flat_map(|q| [q[0], q[1], q[2], q[0], q[2], q[3]]).collect();
        assert!((volume(&p, &idx) - 1.0).abs() < 1e-12);
        let flipped: Vec<u32> = idx.chunks(3).flat_map(|t| [t[0], t[2], t[1]]).collect();
        assert!((volume(&p, &flipped) + 1.0).abs() < 1e-12);
        let square = [DVec3::new(0.0, 0.0, 0.0), DVec3::new(1.0, 0.0, 0.0), DVec3::new(1.0, 0.0, 1.0), DVec3::new(0.0, 0.0, 1.0)];
        assert!((polygon_clearance(&square, DVec3::new(0.5, 0.0, 0.25)) - 0.25).abs() < 1e-12);
        assert!((polygon_clearance(&square, DVec3::new(1.5, 0.0, 0.5)) + 0.5).abs() < 1e-12);
    }
}
