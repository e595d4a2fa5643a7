//! The whole human figure: MakeHuman's CC0 base mesh (hm08) with its macro targets and game-engine skin
//! weights (extracted into `rigs/body/` by `scripts/extract_makehuman.py`), blended for a rig's sex and
//! body weight and fitted so that its measurements at the ANSUR II landmark heights equal the rig's.
//!
//! [`Figure::build`] gives a [`bind::Character`] (feet on the floor at y = 0, facing +Z, metres) whose
//! limb, neck and head bones are named as in [`BONES`]; [`Figure::measure`] measures a mesh the way the
//! fit does (definitions in [`Measurements`]). The fit is a uniform scale to the stature, a monotone
//! vertical remap that puts every landmark at its height, then a smooth per-height scale of the
//! cross-sections in breadth and depth; the arms move rigidly with their shoulders. See docs/design/body.md.

use std::collections::HashMap;
use std::sync::OnceLock;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::bind::{self, Bone, Character};
use crate::rig::Rig;
use crate::torso::TorsoMesh;

static META: &str = include_str!("../rigs/body/body.json");
static BIN: &[u8] = include_bytes!("../rigs/body/body.bin");

/// The bones of the figure besides the spine (`pelvis`, `spine_01..03`, which [`bind`](crate::bind::bind)
/// replaces by the vertebral chain): `neck`, `skull`, and per side (`_l` = the figure's left, +X)
/// `clavicle`, `upperarm`, `lowerarm`, `hand` (fingers included), `thigh`, `calf`, `foot`, `ball` (toes).
pub const BONES: &str = "neck, skull, clavicle_l/_r, upperarm_l/_r, lowerarm_l/_r, hand_l/_r, thigh_l/_r, calf_l/_r, foot_l/_r, ball_l/_r";

/// The spine bones of the source rig, bottom to top.
pub const SPINE_BONES: [&str; 4] = ["pelvis", "spine_01", "spine_02", "spine_03"];

#[derive(Deserialize)]
struct Meta {
    points: usize,
    body_points: usize,
    vertices: usize,
    triangles: usize,
    shapes: Vec<String>,
    scales: HashMap<String, f64>,
    joint_points: Vec<String>,
    bones: Vec<MetaBone>,
}

#[derive(Deserialize)]
struct MetaBone {
    name: String,
    parent: Option<String>,
    head: usize,
}

/// The decoded embedded data.
struct Data {
    meta: Meta,
    base: Vec<DVec3>,
    shapes: HashMap<String, Vec<DVec3>>,
    render_point: Vec<u32>,
    uvs: Vec<[f32; 2]>,
    /// Triangles over render vertices.
    triangles: Vec<u32>,
    /// Triangles over points (for measuring).
    point_triangles: Vec<[u32; 3]>,
    /// Per point triangle, the ids of its edges (corner k to k + 1), and how many edges there are.
    point_edges: Vec<[u32; 3]>,
    edge_count: usize,
    skin_bone: Vec<[u8; 4]>,
    skin_weight: Vec<[u8; 4]>,
}

fn data() -> &'static Data {
    static DATA: OnceLock<Data> = OnceLock::new();
    DATA.get_or_init(|| {
        let meta: Meta = serde_json::from_str(META).expect("rigs/body/body.json is valid (checked by the tests)");
        let mut at = 0usize;
        let mut take = |bytes: usize| {
            let s = &BIN[at..at + bytes];
            at += bytes;
            s
        };
        let i16s = |s: &[u8]| s.chunks_exact(2).map(|c| i16::from_le_bytes([c[0], c[1]])).collect::<Vec<_>>();
        let u16s = |s: &[u8]| s.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect::<Vec<_>>();
        let points = |ints: Vec<i16>, scale: f64| {
            ints.chunks_exact(3).map(|c| DVec3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2])) * scale).collect::<Vec<_>>()
        };
        let p = meta.points;
        let base = points(i16s(take(p * 6)), meta.scales["base"]);
        let mut shapes = HashMap::new();
        for name in &meta.shapes {
            shapes.insert(name.clone(), points(i16s(take(p * 6)), meta.scales[name]));
        }
        let render_point: Vec<u32> = u16s(take(meta.vertices * 2)).into_iter().map(u32::from).collect();
        let uvs = u16s(take(meta.vertices * 4)).chunks_exact(2).map(|c| [f32::from(c[0]) / 65535.0, f32::from(c[1]) / 65535.0]).collect();
        let triangles: Vec<u32> = u16s(take(meta.triangles * 6)).into_iter().map(u32::from).collect();
        let nb = meta.body_points;
        let skin_bone = take(nb * 4).chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
        let skin_weight = take(nb * 4).chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
        assert_eq!(at, BIN.len(), "rigs/body/body.bin has the layout body.json describes");
        let point_triangles: Vec<[u32; 3]> =
            triangles.chunks_exact(3).map(|t| [render_point[t[0] as usize], render_point[t[1] as usize], render_point[t[2] as usize]]).collect();
        let mut edge_id: HashMap<(u32, u32), u32> = HashMap::new();
        let point_edges = point_triangles
            .iter()
            .map(|t| {
                [0, 1, 2].map(|e| {
                    let (a, b) = (t[e], t[(e + 1) % 3]);
                    let n = edge_id.len() as u32;
                    *edge_id.entry((a.min(b), a.max(b))).or_insert(n)
                })
            })
            .collect();
        let edge_count = edge_id.len();
        Data { meta, base, shapes, render_point, uvs, triangles, point_triangles, point_edges, edge_count, skin_bone, skin_weight }
    })
}

/// The figure's measurements, metres (the ANSUR II names in brackets). Heights above the floor:
/// `stature` (top of the head), `cervicale_height` (the back-midline skin level with the neck bone's
/// head), `acromial_height` (the shoulder tips, mean of both sides: the top of the skin 15 mm outside
/// each shoulder joint's centre), `chest_height` (the most forward chest point beside the
/// midline, the bust point), `waist_height` (the omphalion: the deepest dip of the front midline between
/// buttocks and chest), `iliocristale_height` (the iliac crest: the flank's outermost point level with the omphalion, as the
/// mesh has no bone),
/// `buttock_height` (the most backward point of the buttocks). Breadths between the two shoulder tips
/// (`biacromial_breadth`) and across the upper arms swung to hanging, within 15 cm below the tips
/// (`bideltoid_breadth`).
/// Breadth, depth and circumference (the convex hull's perimeter, as a tape spans hollows) of the torso's
/// horizontal section at the chest, waist and buttock heights (`hip_breadth` at the buttock height).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
#[allow(missing_docs)]
pub struct Measurements {
    pub stature: f64,
    pub cervicale_height: f64,
    pub acromial_height: f64,
    pub chest_height: f64,
    pub waist_height: f64,
    pub iliocristale_height: f64,
    pub buttock_height: f64,
    pub biacromial_breadth: f64,
    pub bideltoid_breadth: f64,
    pub chest_breadth: f64,
    pub chest_depth: f64,
    pub chest_circumference: f64,
    pub waist_breadth: f64,
    pub waist_depth: f64,
    pub waist_circumference: f64,
    pub hip_breadth: f64,
    pub buttock_depth: f64,
    pub buttock_circumference: f64,
}

impl Measurements {
    /// `(name, metres)` rows in report order.
    pub fn rows(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("stature", self.stature),
            ("cervicale_height", self.cervicale_height),
            ("acromial_height", self.acromial_height),
            ("chest_height", self.chest_height),
            ("waist_height", self.waist_height),
            ("iliocristale_height", self.iliocristale_height),
            ("buttock_height", self.buttock_height),
            ("biacromial_breadth", self.biacromial_breadth),
            ("bideltoid_breadth", self.bideltoid_breadth),
            ("chest_breadth", self.chest_breadth),
            ("chest_depth", self.chest_depth),
            ("chest_circumference", self.chest_circumference),
            ("waist_breadth", self.waist_breadth),
            ("waist_depth", self.waist_depth),
            ("waist_circumference", self.waist_circumference),
            ("hip_breadth", self.hip_breadth),
            ("buttock_depth", self.buttock_depth),
            ("buttock_circumference", self.buttock_circumference),
        ]
    }

    /// The targets of a rig: its own anthropometry (the ANSUR II regressions of its sample at its
    /// stature and weight, so `--stature` / `--weight` move them).
    pub fn targets(rig: &Rig) -> Measurements {
        let a = &rig.anthropometry;
        Measurements {
            stature: a.stature,
            cervicale_height: a.cervicale_height,
            acromial_height: a.acromial_height,
            chest_height: a.chest_height,
            waist_height: a.waist_height,
            iliocristale_height: a.iliocristale_height,
            buttock_height: a.buttock_height,
            biacromial_breadth: a.shoulder_breadth,
            bideltoid_breadth: a.bideltoid_breadth,
            chest_breadth: a.chest_breadth,
            chest_depth: a.chest_depth,
            chest_circumference: a.chest_circumference,
            waist_breadth: a.waist_breadth,
            waist_depth: a.waist_depth,
            waist_circumference: a.waist_circumference,
            hip_breadth: a.hip_breadth,
            buttock_depth: a.hip_depth,
            buttock_circumference: a.buttock_circumference,
        }
    }
}

/// The rig's sex as the weight of the male shape, from the sample its body model was fitted on:
/// 1 for `male`, 0 for `female`, 0.5 for `pooled` (both sexes weighted equally) or anything else.
pub fn male_share(rig: &Rig) -> f64 {
    match rig.anthropometry.model.sample.as_str() {
        "male" => 1.0,
        "female" => 0.0,
        _ => 0.5,
    }
}

/// Landmark vertices (point indices), chosen once on the blended shape and tracked through the fit.
#[derive(Clone, Debug)]
struct Landmarks {
    /// Per point, the skin share of the left and right arm (upper arm, forearm, hand).
    arm_share: Vec<[f64; 2]>,
    shoulders: [usize; 2],
    elbows: [usize; 2],
    top: usize,
    cervicale: usize,
    acromion: [usize; 2],
    chest: usize,
    navel: usize,
    iliocristale: usize,
    buttock: usize,
}

/// Monotone piecewise-cubic interpolation (Fritsch–Carlson), constant extrapolation of the slope ends.
struct Monotone {
    xs: Vec<f64>,
    ys: Vec<f64>,
    ms: Vec<f64>,
    /// Extrapolate linearly with the end slopes (true) or hold the end values (false).
    linear_ends: bool,
}

impl Monotone {
    fn new(xs: Vec<f64>, ys: Vec<f64>, linear_ends: bool) -> Monotone {
        let n = xs.len();
        let d: Vec<f64> = (0..n - 1).map(|i| (ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i])).collect();
        let mut ms = vec![0.0; n];
        ms[0] = d[0];
        ms[n - 1] = d[n - 2];
        for i in 1..n - 1 {
            ms[i] = if d[i - 1] * d[i] <= 0.0 { 0.0 } else { 2.0 / (1.0 / d[i - 1] + 1.0 / d[i]) };
        }
        Monotone { xs, ys, ms, linear_ends }
    }

    /// Where `x` falls among the knots `xs` and its Hermite weights there: [`Monotone::at_basis`] of
    /// any curve on these knots then equals [`Monotone::at`] of `x`.
    fn basis(xs: &[f64], x: f64) -> Basis {
        let n = xs.len();
        if x <= xs[0] {
            return Basis::Below(x);
        }
        if x >= xs[n - 1] {
            return Basis::Above(x);
        }
        let i = xs.partition_point(|&v| v <= x) - 1;
        let h = xs[i + 1] - xs[i];
        let t = (x - xs[i]) / h;
        let (t2, t3) = (t * t, t * t * t);
        Basis::Inside(i, [2.0 * t3 - 3.0 * t2 + 1.0, (t3 - 2.0 * t2 + t) * h, -2.0 * t3 + 3.0 * t2, (t3 - t2) * h])
    }

    /// The curve at the abscissa of `b` (from [`Monotone::basis`] on this curve's knots).
    fn at_basis(&self, b: &Basis) -> f64 {
        let n = self.xs.len();
        match *b {
            Basis::Below(x) => self.ys[0] + if self.linear_ends { self.ms[0] * (x - self.xs[0]) } else { 0.0 },
            Basis::Above(x) => self.ys[n - 1] + if self.linear_ends { self.ms[n - 1] * (x - self.xs[n - 1]) } else { 0.0 },
            Basis::Inside(i, c) => c[0] * self.ys[i] + c[1] * self.ms[i] + c[2] * self.ys[i + 1] + c[3] * self.ms[i + 1],
        }
    }

    fn at(&self, x: f64) -> f64 {
        self.at_basis(&Monotone::basis(&self.xs, x))
    }
}

/// An abscissa placed among a [`Monotone`]'s knots: below the first, above the last, or inside interval
/// `i` with its four Hermite weights (values and slopes at both ends, the slopes' already times the
/// interval's length).
#[derive(Clone, Copy, Debug)]
enum Basis {
    Below(f64),
    Above(f64),
    Inside(usize, [f64; 4]),
}

/// A horizontal section of the torso: extents and the convex hull's perimeter, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Section {
    min_x: f64,
    max_x: f64,
    min_z: f64,
    max_z: f64,
    perimeter: f64,
}

/// The section at height `y` of the loop of the figure's triangles that passes closest to the vertical axis x = 0
/// (the torso, not an arm), or `None` if the plane misses the mesh. With `arm` (per point, the skin
/// share of the left and right arm), the points of the loop that are mostly arm skin (the armpit's
/// fold where the loop runs into it) are left out of the extents and hull: a caliper and a tape
/// measure the torso.
///
/// `only` (increasing triangle numbers), when given, are the triangles that may cross the plane; the
/// others must not (see [`Sieve`]).
fn section(points: &[DVec3], d: &Data, y: f64, arm: Option<&[[f64; 2]]>, only: Option<&[u32]>) -> Option<Section> {
    thread_local! {
        /// Per edge, the cut point on it (usize::MAX: none yet); kept all MAX between calls.
        static EDGE_CUT: std::cell::RefCell<Vec<usize>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    EDGE_CUT.with_borrow_mut(|edge_cut| {
        edge_cut.resize(d.edge_count, usize::MAX);
        let mut touched = Vec::new();
        let s = section_with(points, d, y, arm, only, edge_cut, &mut touched);
        for e in touched {
            edge_cut[e as usize] = usize::MAX;
        }
        s
    })
}

/// [`section`] with its per-edge scratch (all `usize::MAX` on entry); the edges it sets are pushed to
/// `touched`.
fn section_with(
    points: &[DVec3],
    d: &Data,
    y: f64,
    arm: Option<&[[f64; 2]]>,
    only: Option<&[u32]>,
    edge_cut: &mut [usize],
    touched: &mut Vec<u32>,
) -> Option<Section> {
    let mut cut: Vec<(f64, f64)> = Vec::new();
    let mut is_arm: Vec<bool> = Vec::new();
    let mut parent: Vec<usize> = Vec::new();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let all = || 0..d.point_triangles.len() as u32;
    let tris: Box<dyn Iterator<Item = u32>> = match only {
        Some(only) => Box::new(only.iter().copied()),
        None => Box::new(all()),
    };
    for n in tris {
        let (t, edges) = (&d.point_triangles[n as usize], &d.point_edges[n as usize]);
        let mut ids = [0usize; 2];
        let mut k = 0;
        for e in 0..3 {
            let (a, b) = (t[e], t[(e + 1) % 3]);
            let (pa, pb) = (points[a as usize], points[b as usize]);
            if (pa.y > y) != (pb.y > y) && k < 2 {
                let slot = &mut edge_cut[edges[e] as usize];
                if *slot == usize::MAX {
                    touched.push(edges[e]);
                    let s = (y - pa.y) / (pb.y - pa.y);
                    let p = pa + (pb - pa) * s;
                    cut.push((p.x, p.z));
                    is_arm.push(arm.is_some_and(|sh| {
                        let share = |i: u32| sh[i as usize][0] + sh[i as usize][1];
                        share(a) * (1.0 - s) + share(b) * s > 0.5
                    }));
                    parent.push(parent.len());
                    *slot = cut.len() - 1;
                }
                ids[k] = *slot;
                k += 1;
            }
        }
        if k == 2 {
            let (ra, rb) = (find(&mut parent, ids[0]), find(&mut parent, ids[1]));
            parent[ra] = rb;
        }
    }
    let seed = (0..cut.len()).min_by(|&a, &b| cut[a].0.abs().total_cmp(&cut[b].0.abs()))?;
    let root = find(&mut parent, seed);
    let mut pts: Vec<(f64, f64)> = (0..cut.len()).filter(|&i| find(&mut parent, i) == root && !is_arm[i]).map(|i| cut[i]).collect();
    if pts.is_empty() {
        return None;
    }
    let (mut s, mut first) = (Section { min_x: 0.0, max_x: 0.0, min_z: 0.0, max_z: 0.0, perimeter: 0.0 }, true);
    for &(x, z) in &pts {
        if first {
            s = Section { min_x: x, max_x: x, min_z: z, max_z: z, perimeter: 0.0 };
            first = false;
        }
        s.min_x = s.min_x.min(x);
        s.max_x = s.max_x.max(x);
        s.min_z = s.min_z.min(z);
        s.max_z = s.max_z.max(z);
    }
    s.perimeter = hull_perimeter(&mut pts);
    Some(s)
}

/// Perimeter of the convex hull of 2-D points (Andrew's monotone chain).
pub(crate) fn hull_perimeter(pts: &mut [(f64, f64)]) -> f64 {
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let mut hull: Vec<(f64, f64)> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    (0..hull.len())
        .map(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
            ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
        })
        .sum()
}

/// The built figure: the character to bind, its spine bones and what was measured against what.
#[derive(Clone, Debug)]
pub struct Figure {
    /// The fitted, skinned mesh and its bones (spine bones included; world-aligned rest frames).
    pub character: Character,
    /// Indices of the spine bones in `character.bones`, bottom to top.
    pub spine: Vec<usize>,
    /// The top of the head (the `head` end site), metres.
    pub top: DVec3,
    /// The built mesh's measurements.
    pub measured: Measurements,
    /// What the fit aimed at ([`Measurements::targets`]).
    pub targets: Measurements,
}

/// Per-point skin shares of two bone sets (left, right), from the skin weights; joint points get 1 when
/// `joints` names part of their cube name (e.g. `elbow`) on that side, else 0.
fn shares(d: &Data, sets: [&[&str]; 2], joints: &[&str]) -> Vec<[f64; 2]> {
    let bone = |n: &&str| d.meta.bones.iter().position(|b| b.name == *n).expect("bone in body.json");
    let ids: [Vec<usize>; 2] = sets.map(|set| set.iter().map(bone).collect());
    let mut out: Vec<[f64; 2]> = (0..d.meta.body_points)
        .map(|i| {
            let mut a = [0.0; 2];
            for k in 0..4 {
                let w = f64::from(d.skin_weight[i][k]) / 255.0;
                for (s, set) in ids.iter().enumerate() {
                    if set.contains(&(d.skin_bone[i][k] as usize)) {
                        a[s] += w;
                    }
                }
            }
            a
        })
        .collect();
    for name in &d.meta.joint_points {
        let mut a = [0.0; 2];
        for (s, prefix) in ["joint-l-", "joint-r-"].iter().enumerate() {
            if name.starts_with(prefix) && joints.iter().any(|j| name.contains(j)) {
                a[s] = 1.0;
            }
        }
        out.push(a);
    }
    out
}

/// Per-point rigid-arm weights: each side's share of upper arm, forearm and hand (joint points: 1 for
/// the elbow and hand).
fn arm_shares(d: &Data) -> Vec<[f64; 2]> {
    shares(d, [&["upperarm_l", "lowerarm_l", "hand_l"], &["upperarm_r", "lowerarm_r", "hand_r"]], &["elbow", "hand"])
}

/// How rigidly a point follows its shoulder in the fit, from its arm share: 0 below 0.4 (the side of
/// the chest and the back, which the MakeHuman weights give partly to the upper arm, follow the torso's
/// sections), 1 above 0.9, smooth between.
fn rigid_arm(a: [f64; 2]) -> [f64; 2] {
    let r = a.map(|x| {
        let u = ((x - 0.4) / 0.5).clamp(0.0, 1.0);
        u * u * (3.0 - 2.0 * u)
    });
    let t = r[0] + r[1];
    if t > 1.0 { r.map(|x| x / t) } else { r }
}

fn joint_point(d: &Data, cube: &str) -> usize {
    d.meta.body_points + d.meta.joint_points.iter().position(|n| n == cube).expect("joint cube in body.json")
}

/// How far outside the shoulder joint's centre the acromion's tip lies, metres.
const ACROMION_OUT: f64 = 0.015;

fn landmarks(d: &Data, p: &[DVec3]) -> Landmarks {
    let nb = d.meta.body_points;
    let body = || (0..nb).map(|i| (i, p[i]));
    let by = |it: &mut dyn Iterator<Item = (usize, DVec3)>, key: &dyn Fn(DVec3) -> f64| {
        it.min_by(|a, b| key(a.1).total_cmp(&key(b.1))).map(|x| x.0).expect("landmark region is not empty")
    };
    let neck = p[joint_point(d, "joint-neck")];
    let hip = p[joint_point(d, "joint-l-upper-leg")];
    let spine4 = joint_point(d, "joint-spine-4");
    let top = by(&mut body(), &|q| -q.y);
    let cervicale = by(&mut body().filter(|(_, q)| q.x.abs() < 0.004 && q.z < neck.z), &|q| (q.y - neck.y).abs());
    let acromion = [1.0, -1.0].map(|side: f64| {
        let sh = p[joint_point(d, if side > 0.0 { "joint-l-shoulder" } else { "joint-r-shoulder" })];
        by(&mut body().filter(|(_, q)| (q.z - sh.z).abs() < 0.03 && q.y > sh.y && (q.x - sh.x - side * ACROMION_OUT).abs() < 0.01), &|q| -q.y)
    });
    let sh_y = p[acromion[0]].y;
    let chest = by(&mut body().filter(|(_, q)| q.x > 0.03 && q.x < 0.2 && q.y > sh_y - 0.4 && q.y < sh_y - 0.1), &|q| -q.z);
    let buttock = by(&mut body().filter(|(_, q)| q.x.abs() < 0.2 && q.y > hip.y - 0.15 && q.y < p[spine4].y), &|q| q.z);
    // The navel: the front-midline vertex deepest below the mean of its neighbours within ±3 cm.
    let mut mid: Vec<(usize, DVec3)> =
        body().filter(|(_, q)| q.x.abs() < 0.004 && q.z > hip.z && q.y > p[buttock].y + 0.05 && q.y < p[chest].y - 0.1).collect();
    mid.sort_by(|a, b| a.1.y.total_cmp(&b.1.y));
    let navel = (0..mid.len())
        .map(|i| {
            let near: Vec<f64> = mid.iter().filter(|m| (m.1.y - mid[i].1.y).abs() < 0.03).map(|m| m.1.z).collect();
            (mid[i].0, mid[i].1.z - near.iter().sum::<f64>() / near.len() as f64)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|x| x.0)
        .expect("front midline has vertices");
    // The iliac crest is bone, not skin: the mesh's is taken at the omphalion level on the flank (the
    // midaxillary line), where the ANSUR II means put it within 5 mm (men) and 16 mm (women).
    let nv = p[navel];
    let iliocristale = by(&mut body().filter(|(_, q)| (q.y - nv.y).abs() < 0.01 && q.x > 0.0 && q.x < 0.3), &|q| -q.x);
    let shoulders = [joint_point(d, "joint-l-shoulder"), joint_point(d, "joint-r-shoulder")];
    let elbows = [joint_point(d, "joint-l-elbow"), joint_point(d, "joint-r-elbow")];
    Landmarks { arm_share: arm_shares(d), shoulders, elbows, top, cervicale, acromion, chest, navel, iliocristale, buttock }
}

/// Measures points (all points: body vertices, then joint points) with the given landmarks.
fn measure_points(d: &Data, p: &[DVec3], lm: &Landmarks) -> Measurements {
    measure_sieved(d, p, lm, None, None)
}

/// The triangles that can cross the measuring planes during the lateral fit, which moves no point in
/// height but the arms' (their rigid swing): per plane height (the landmarks' at the start), every
/// triangle with an arm point whose corners' height ranges reach it and the others that straddle it.
struct Sieve {
    heights: Vec<(f64, Vec<u32>)>,
}

impl Sieve {
    /// `reach[i]`: the lowest and highest height point `i` can take in the fit when `moving[i]`.
    fn new(d: &Data, p: &[DVec3], moving: &[bool], reach: &[[f64; 2]], heights: &[f64]) -> Sieve {
        let heights = heights
            .iter()
            .map(|&y| {
                let tris = (0..d.point_triangles.len() as u32)
                    .filter(|&n| {
                        let t = d.point_triangles[n as usize];
                        if t.iter().any(|&i| moving[i as usize]) {
                            let lo = t.iter().map(|&i| if moving[i as usize] { reach[i as usize][0] } else { p[i as usize].y }).fold(f64::INFINITY, f64::min);
                            let hi =
                                t.iter().map(|&i| if moving[i as usize] { reach[i as usize][1] } else { p[i as usize].y }).fold(f64::NEG_INFINITY, f64::max);
                            return lo <= y && y <= hi;
                        }
                        let above = t.map(|i| p[i as usize].y > y);
                        above[0] != above[1] || above[1] != above[2]
                    })
                    .collect();
                (y, tris)
            })
            .collect();
        Sieve { heights }
    }

    /// The triangles to cut at height `y`, if it is one of the sieve's heights.
    fn at(&self, y: f64) -> Option<&[u32]> {
        self.heights.iter().find(|h| h.0 == y).map(|h| h.1.as_slice())
    }
}

/// [`measure_points`] cutting only the triangles of `sieve` where it has the plane's height, and with
/// `deltoid`, looking for the bideltoid breadth among those body points only (the others must be off
/// the arms and outside the 15 cm below the shoulder tips).
fn measure_sieved(d: &Data, p: &[DVec3], lm: &Landmarks, sieve: Option<&Sieve>, deltoid: Option<&[u32]>) -> Measurements {
    let acr = (p[lm.acromion[0]].y + p[lm.acromion[1]].y) / 2.0;
    let sec = |y: f64| {
        section(p, d, y, Some(&lm.arm_share), sieve.and_then(|s| s.at(y))).unwrap_or(Section { min_x: 0.0, max_x: 0.0, min_z: 0.0, max_z: 0.0, perimeter: 0.0 })
    };
    let (chest, waist, butt) = (sec(p[lm.chest].y), sec(p[lm.navel].y), sec(p[lm.buttock].y));
    // Bideltoid: across the upper arms lowered to hanging (each arm's points linearly blended, by their
    // arm skin weight, with their swing about the shoulder joint that makes shoulder–elbow vertical), the
    // widest within 15 cm below the shoulder tips.
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let swings = [0, 1].map(|side| {
        let (sh, el) = (p[lm.shoulders[side]], p[lm.elbows[side]]);
        let a = (el - sh).truncate();
        (sh.truncate(), glam::DMat2::from_angle(-a.x.atan2(-a.y)))
    });
    let all = || p[..d.meta.body_points].iter().zip(&lm.arm_share);
    let points: Box<dyn Iterator<Item = (&DVec3, &[f64; 2])>> = match deltoid {
        Some(list) => Box::new(list.iter().map(|&i| (&p[i as usize], &lm.arm_share[i as usize]))),
        None => Box::new(all()),
    };
    for (q, share) in points {
        let mut r = q.truncate() * (1.0 - share[0] - share[1]);
        for side in 0..2 {
            let (c, rot) = swings[side];
            r += (rot * (q.truncate() - c) + c) * share[side];
        }
        if r.y <= acr && r.y >= acr - 0.15 {
            lo = lo.min(r.x);
            hi = hi.max(r.x);
        }
    }
    Measurements {
        stature: p[lm.top].y,
        cervicale_height: p[lm.cervicale].y,
        acromial_height: acr,
        chest_height: p[lm.chest].y,
        waist_height: p[lm.navel].y,
        iliocristale_height: p[lm.iliocristale].y,
        buttock_height: p[lm.buttock].y,
        biacromial_breadth: (p[lm.acromion[0]].x - p[lm.acromion[1]].x).abs(),
        bideltoid_breadth: hi - lo,
        chest_breadth: chest.max_x - chest.min_x,
        chest_depth: chest.max_z - chest.min_z,
        chest_circumference: chest.perimeter,
        waist_breadth: waist.max_x - waist.min_x,
        waist_depth: waist.max_z - waist.min_z,
        waist_circumference: waist.perimeter,
        hip_breadth: butt.max_x - butt.min_x,
        buttock_depth: butt.max_z - butt.min_z,
        buttock_circumference: butt.perimeter,
    }
}

/// MakeHuman's weight parameter (0 = minimum, 0.5 = average, 1 = maximum) for a rig: its body mass
/// index against the mean of its sample at its stature (the sample's regression of weight on
/// stature), ±8 kg/m² spanning the range.
pub fn weight_param(rig: &Rig) -> f64 {
    let a = &rig.anthropometry;
    let w = &a.model.weight_on_stature;
    let mean_kg = w.intercept + w.per_stature * a.stature;
    let bmi_diff = (a.weight_kg - mean_kg) / a.stature.powi(2);
    (0.5 + bmi_diff / 16.0).clamp(0.0, 1.0)
}

/// Blends the macro shapes: `male` in [0, 1] (0 female), `weight` in [0, 1] (0.5 average); metres,
/// feet on the floor, the midline at x = 0.
fn blend(d: &Data, male: f64, weight: f64) -> Vec<DVec3> {
    let (lo, hi) = ((0.5 - weight).max(0.0) * 2.0, (weight - 0.5).max(0.0) * 2.0);
    let s = |n: &str| &d.shapes[n];
    let (f, f_min, f_max) = (s("female"), s("female_minweight"), s("female_maxweight"));
    let (m, m_min, m_max) = (s("male"), s("male_minweight"), s("male_maxweight"));
    let mut p: Vec<DVec3> =
        (0..d.meta.points).map(|i| d.base[i] + (f[i] + f_min[i] * lo + f_max[i] * hi) * (1.0 - male) + (m[i] + m_min[i] * lo + m_max[i] * hi) * male).collect();
    let floor = p[..d.meta.body_points].iter().map(|q| q.y).fold(f64::INFINITY, f64::min);
    for q in &mut p {
        q.y -= floor;
    }
    p
}

impl Figure {
    /// Builds the figure for `rig`: blended for its sex and weight, fitted to [`Measurements::targets`].
    pub fn build(rig: &Rig) -> Figure {
        let d = data();
        let targets = Measurements::targets(rig);
        let mut p = blend(d, male_share(rig), weight_param(rig));
        let lm = landmarks(d, &p);
        // Uniform scale to the stature, about the floor below the midline.
        let k = targets.stature / p[lm.top].y;
        for q in &mut p {
            *q *= k;
        }
        // Vertical remap: landmarks to their target heights (pairs out of order merged).
        let vmap = vertical_map(&measure_points(d, &p, &lm), &targets);
        let v: Vec<DVec3> = p.iter().map(|q| DVec3::new(q.x, vmap.at(q.y), q.z)).collect();
        let lateral = Lateral::new(d, &p, v, &targets);
        let out = lateral.fit(d, &lm, &targets);
        let measured = measure_points(d, &out, &lm);
        let top = out[lm.top];
        Figure {
            character: character(d, &out),
            spine: SPINE_BONES.iter().map(|n| d.meta.bones.iter().position(|b| b.name == *n).expect("spine bone")).collect(),
            top,
            measured,
            targets,
        }
    }
}

/// The monotone map of heights that takes the measured landmark heights `m0` to the targets' (buttock,
/// omphalion, bust point, shoulder tips, cervicale, top of head; the floor stays), neighbouring pairs
/// whose order disagrees with the targets' merged into their mean.
fn vertical_map(m0: &Measurements, targets: &Measurements) -> Monotone {
    let mut knots = vec![(0.0, 0.0)];
    for (src, dst) in [
        (m0.buttock_height, targets.buttock_height),
        (m0.waist_height, targets.waist_height),
        (m0.chest_height, targets.chest_height),
        (m0.acromial_height, targets.acromial_height),
        (m0.cervicale_height, targets.cervicale_height),
        (m0.stature, targets.stature),
    ] {
        knots.push((src, dst));
    }
    knots.sort_by(|a, b| a.1.total_cmp(&b.1));
    let mut merged: Vec<(f64, f64, f64)> = Vec::new(); // (Σ src, Σ dst, count)
    for (s, t) in knots {
        merged.push((s, t, 1.0));
        while merged.len() >= 2 {
            let (a, b) = (merged[merged.len() - 2], merged[merged.len() - 1]);
            if b.0 / b.2 > a.0 / a.2 + 0.005 {
                break;
            }
            merged.pop();
            merged.pop();
            merged.push((a.0 + b.0, a.1 + b.1, a.2 + b.2));
        }
    }
    Monotone::new(merged.iter().map(|m| m.0 / m.2).collect(), merged.iter().map(|m| m.1 / m.2).collect(), true)
}

/// The lateral fit of the remapped points: per-level scales in breadth (about x = 0) and depth (about
/// the section's centre), smooth in height, 1 from the neck up; arms follow their shoulder rigidly.
struct Lateral<'a> {
    /// Points before the vertical remap (the arms' rigid motion is taken from them).
    p: &'a [DVec3],
    /// Points after it.
    v: Vec<DVec3>,
    levels: [f64; 5],
    sq_levels: [f64; 5],
    /// Per point, the left and right arm's rigid share; and the upper arms' shares.
    arms: Vec<[f64; 2]>,
    upper: Vec<[f64; 2]>,
    shoulders: [usize; 2],
    /// Per point of `v`, what its lateral scaling needs that no round changes.
    at: Vec<Place>,
    /// Per point of `p` and side, its offset from that upper arm's axis.
    perp: Vec<[DVec3; 2]>,
}

/// One round's lateral scaling ([`Lateral::scaled`]): the curves and the shoulders' motion, computed
/// once for all points.
struct Scaled<'l, 'a> {
    lateral: &'l Lateral<'a>,
    fx: Monotone,
    fz: Monotone,
    fk: Monotone,
    thick: f64,
    /// How far each shoulder point moves.
    moved: [DVec3; 2],
}

impl Scaled<'_, '_> {
    /// A remapped point `q` scaled across at its place.
    fn lat(&self, q: DVec3, at: &Place) -> DVec3 {
        let c = at.cz;
        let f = match at.diagonal {
            Some(g) => 1.0 + self.fk.at_basis(&at.square) * g,
            None => 1.0,
        };
        DVec3::new(q.x * f * self.fx.at_basis(&at.level), q.y, c + (q.z - c) * f * self.fz.at_basis(&at.level))
    }

    /// Point `i` of the fitted figure: scaled across, and where it is arm, moved with its shoulder.
    fn point(&self, i: usize) -> DVec3 {
        let l = self.lateral;
        let (q, at, orig, perp, a, u) = (l.v[i], &l.at[i], l.p[i], &l.perp[i], &l.arms[i], &l.upper[i]);
        let arm = |orig: DVec3, perp: DVec3, side: usize, up: f64| orig + self.moved[side] + perp * ((self.thick - 1.0) * up);
        let t = a[0] + a[1];
        self.lat(q, at) * (1.0 - t) + arm(orig, perp[0], 0, u[0]) * a[0] + arm(orig, perp[1], 1, u[1]) * a[1]
    }
}

/// A remapped point's place in the lateral fit: its height among the levels and squareness levels,
/// the section centre's depth there and the squareness direction factor `(2uw / r²)²` (none at the
/// centre).
struct Place {
    level: Basis,
    square: Basis,
    cz: f64,
    diagonal: Option<f64>,
}

impl<'a> Lateral<'a> {
    fn new(d: &Data, p: &'a [DVec3], v: Vec<DVec3>, targets: &Measurements) -> Lateral<'a> {
        let t = targets;
        let levels = [t.buttock_height, t.waist_height, t.chest_height, t.acromial_height, t.cervicale_height];
        let centre: Vec<f64> = levels.iter().map(|&y| section(&v, d, y, None, None).map_or(0.0, |s| (s.min_z + s.max_z) / 2.0)).collect();
        // Squareness: a push of the section's diagonals (1 + κ·sin²2θ about its centre, θ in the section
        // normalized by the target breadth and depth) that changes the circumference, not the extents.
        let sq_levels = [t.buttock_height - 0.12, t.buttock_height, t.waist_height, t.chest_height, t.acromial_height];
        let half = |v: [f64; 3]| Monotone::new(levels.to_vec(), vec![v[0] / 2.0, v[1] / 2.0, v[2] / 2.0, v[2] / 2.0, v[2] / 2.0], false);
        let shoulders = [joint_point(d, "joint-l-shoulder"), joint_point(d, "joint-r-shoulder")];
        let elbows = [joint_point(d, "joint-l-elbow"), joint_point(d, "joint-r-elbow")];
        let (cz, half_x, half_z) = (
            Monotone::new(levels.to_vec(), centre, false),
            half([t.hip_breadth, t.waist_breadth, t.chest_breadth]),
            half([t.buttock_depth, t.waist_depth, t.chest_depth]),
        );
        let at = v
            .iter()
            .map(|q| {
                let level = Monotone::basis(&levels, q.y);
                let c = cz.at_basis(&level);
                let (u, w) = (q.x / half_x.at_basis(&level), (q.z - c) / half_z.at_basis(&level));
                let r2 = u * u + w * w;
                Place { level, square: Monotone::basis(&sq_levels, q.y), cz: c, diagonal: (r2 > 1e-12).then(|| (2.0 * u * w / r2).powi(2)) }
            })
            .collect();
        let axes: [DVec3; 2] = [0, 1].map(|s| (p[elbows[s]] - p[shoulders[s]]).normalize());
        let perp = p
            .iter()
            .map(|orig| {
                [0, 1].map(|side| {
                    let o = *orig - p[shoulders[side]];
                    o - axes[side] * o.dot(axes[side])
                })
            })
            .collect();
        Lateral {
            p,
            levels,
            sq_levels,
            arms: arm_shares(d).into_iter().map(rigid_arm).collect(),
            upper: shares(d, [&["upperarm_l"], &["upperarm_r"]], &[]),
            shoulders,
            at,
            perp,
            v,
        }
    }

    /// The lateral scaling with scales `sx`, `sz` per level, squareness `kappa` per squareness level
    /// and the upper arms' thickness factor `thick` ([`Scaled::point`] gives the points).
    fn scaled(&self, sx: &[f64], sz: &[f64], kappa: &[f64], thick: f64) -> Scaled<'_, 'a> {
        let mut scaled = Scaled {
            lateral: self,
            fx: Monotone::new(self.levels.to_vec(), sx.to_vec(), false),
            fz: Monotone::new(self.levels.to_vec(), sz.to_vec(), false),
            fk: Monotone::new(self.sq_levels.to_vec(), kappa.to_vec(), false),
            thick,
            moved: [DVec3::ZERO; 2],
        };
        scaled.moved = self.shoulders.map(|s| scaled.lat(self.v[s], &self.at[s]) - self.p[s]);
        scaled
    }

    /// 40 rounds of damped multiplicative updates of the scales, squareness and arm thickness towards
    /// the targets; the fitted points.
    fn fit(&self, d: &Data, lm: &Landmarks, targets: &Measurements) -> Vec<DVec3> {
        let mut sx = vec![1.0; self.levels.len()];
        let mut sz = vec![1.0; self.levels.len()];
        let mut kappa = vec![0.0; self.sq_levels.len()];
        let mut thick = 1.0;
        let mut scaled = self.scaled(&sx, &sz, &kappa, thick);
        let mut out: Vec<DVec3> = (0..self.v.len()).map(|i| scaled.point(i)).collect();
        // Points off the arms keep their height in every round (`Scaled::point` moves them only across).
        let moving: Vec<bool> = self.arms.iter().map(|a| a[0] + a[1] != 0.0).collect();
        // An arm point's height is affine in the arm thickness alone (its shoulder's rise is fixed), so
        // its range over the thickness's clamp [0.7, 1.8] is that of the ends (1 µm spare for rounding).
        let (thin, thick_end) = (self.scaled(&sx, &sz, &kappa, 0.7), self.scaled(&sx, &sz, &kappa, 1.8));
        let reach: Vec<[f64; 2]> = (0..self.v.len())
            .map(|i| {
                if !moving[i] {
                    return [0.0; 2];
                }
                let (a, b) = (thin.point(i).y, thick_end.point(i).y);
                [a.min(b) - 1e-6, a.max(b) + 1e-6]
            })
            .collect();
        let sieve = Sieve::new(d, &out, &moving, &reach, &[out[lm.chest].y, out[lm.navel].y, out[lm.buttock].y]);
        // Between rounds only what the next measurement reads is recomputed: the landmarks, the
        // shoulders and elbows, the sieved triangles' points and the body points with arm skin; and,
        // once the shoulder tips are known, the other body points in the bideltoid band (their height
        // is fixed, so they are kept sorted by it).
        let nb = d.meta.body_points;
        let on_arm = |i: usize| lm.arm_share[i] != [0.0, 0.0];
        let mut read = vec![false; self.v.len()];
        for i in [lm.top, lm.cervicale, lm.acromion[0], lm.acromion[1], lm.chest, lm.navel, lm.iliocristale, lm.buttock] {
            read[i] = true;
        }
        for i in lm.shoulders.into_iter().chain(lm.elbows) {
            read[i] = true;
        }
        for (_, tris) in &sieve.heights {
            for &n in tris {
                for i in d.point_triangles[n as usize] {
                    read[i as usize] = true;
                }
            }
        }
        let arm_points: Vec<u32> = (0..nb).filter(|&i| on_arm(i)).map(|i| i as u32).collect();
        for &i in &arm_points {
            read[i as usize] = true;
        }
        let read: Vec<usize> = (0..self.v.len()).filter(|&i| read[i]).collect();
        let mut band: Vec<(f64, u32)> = (0..nb).filter(|&i| !on_arm(i) && !moving[i]).map(|i| (out[i].y, i as u32)).collect();
        band.sort_by(|a, b| a.0.total_cmp(&b.0));
        for round in 0..40 {
            let deltoid = (round > 0).then(|| {
                let acr = (out[lm.acromion[0]].y + out[lm.acromion[1]].y) / 2.0;
                let (from, to) = (band.partition_point(|b| b.0 < acr - 0.15), band.partition_point(|b| b.0 <= acr));
                let mut list = arm_points.clone();
                for &(_, i) in &band[from..to.max(from)] {
                    out[i as usize] = scaled.point(i as usize);
                    list.push(i);
                }
                list
            });
            let m = measure_sieved(d, &out, lm, Some(&sieve), deltoid.as_deref());
            let ratio = |t: f64, x: f64| {
                if x > 1e-6 { (t / x).clamp(0.5, 2.0).powf(0.7) } else { 1.0 }
            };
            let push = |k: &mut f64, t: f64, x: f64| *k = (*k + 1.0 * (ratio(t, x) - 1.0)).clamp(-0.2, 1.2);
            sx[0] *= ratio(targets.hip_breadth, m.hip_breadth);
            sz[0] *= ratio(targets.buttock_depth, m.buttock_depth);
            sx[1] *= ratio(targets.waist_breadth, m.waist_breadth);
            sz[1] *= ratio(targets.waist_depth, m.waist_depth);
            sx[2] *= ratio(targets.chest_breadth, m.chest_breadth);
            sz[2] *= ratio(targets.chest_depth, m.chest_depth);
            sx[3] *= ratio(targets.biacromial_breadth, m.biacromial_breadth);
            sz[3] = sz[2];
            push(&mut kappa[1], targets.buttock_circumference, m.buttock_circumference);
            push(&mut kappa[2], targets.waist_circumference, m.waist_circumference);
            push(&mut kappa[3], targets.chest_circumference, m.chest_circumference);
            // The upper arms' thickness (about their axis) carries the bideltoid breadth beyond the
            // shoulders: ∂(bideltoid)/∂thick ≈ the breadth the two arms add.
            let added = (m.bideltoid_breadth - m.biacromial_breadth).max(0.02);
            thick = (thick * (1.0 + 0.7 * (targets.bideltoid_breadth - m.bideltoid_breadth) / added)).clamp(0.7, 1.8);
            scaled = self.scaled(&sx, &sz, &kappa, thick);
            if round == 39 {
                out = (0..self.v.len()).map(|i| scaled.point(i)).collect();
            } else {
                for &i in &read {
                    out[i] = scaled.point(i);
                }
            }
        }
        out
    }
}

/// The skinned mesh and bones from fitted points.
fn character(d: &Data, p: &[DVec3]) -> Character {
    let mut normals = vec![DVec3::ZERO; d.meta.body_points];
    for t in &d.point_triangles {
        let [a, b, c] = t.map(|i| p[i as usize]);
        let n = (b - a).cross(c - a);
        for &i in t {
            normals[i as usize] += n;
        }
    }
    let rp = &d.render_point;
    let mesh = TorsoMesh {
        positions: rp.iter().map(|&i| p[i as usize].as_vec3()).collect(),
        normals: rp.iter().map(|&i| normals[i as usize].normalize_or(DVec3::Y).as_vec3()).collect(),
        uvs: d.uvs.iter().map(|uv| [uv[0], 1.0 - uv[1]]).collect(),
        indices: d.triangles.clone(),
        joints: rp.iter().map(|&i| d.skin_bone[i as usize].map(u16::from)).collect(),
        weights: rp
            .iter()
            .map(|&i| {
                let w = d.skin_weight[i as usize].map(|x| f32::from(x) / 255.0);
                let mut w = w;
                w[0] = 1.0 - w[1..].iter().sum::<f32>();
                w
            })
            .collect(),
    };
    let bones = d
        .meta
        .bones
        .iter()
        .map(|b| Bone {
            name: b.name.clone(),
            parent: b.parent.as_ref().map(|n| d.meta.bones.iter().position(|x| &x.name == n).expect("parent bone listed")),
            rest: bind::world_aligned(p[b.head].as_vec3()),
        })
        .collect();
    Character { mesh, bones }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_data_decodes() {
        let d = data();
        assert_eq!(d.render_point.len(), d.meta.vertices);
        assert!(d.triangles.iter().all(|&i| (i as usize) < d.meta.vertices));
        assert!(d.render_point.iter().all(|&i| (i as usize) < d.meta.body_points));
    }
}
