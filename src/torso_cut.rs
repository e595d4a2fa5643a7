//! The torso cut from the bound figure: the figure's mesh cut by planes at the shoulders, the hips and
//! the neck, every cut capped flat (a closed surface, wound outward), the limbs' weights moved
//! onto the vertebra they hang from and the limb bones dropped, so the torso rides on the vertebral
//! chain alone. The planes' placement: docs/design/body.md ("The torso cut").

use std::collections::HashMap;

use glam::{DVec2, DVec3, Vec3};

use crate::pose::Skeleton;
use crate::rig::Rig;
use crate::torso::TorsoMesh;

/// Vertices closer to a cutting plane than this are moved onto it (metres), so the cut makes no
/// sliver triangles.
const SNAP: f64 = 0.008;

/// A cut: within `radius` of `origin`, the points `p` with `(p − origin) · normal > 0` go; everything
/// farther than `radius` stays (a disc-shaped knife, so a limb's cut does not reach the trunk).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// A point of the plane, metres.
    pub origin: DVec3,
    /// Unit normal pointing at the part cut away.
    pub normal: DVec3,
    /// Reach of the cut from `origin`, metres (`f64::INFINITY`: the whole plane).
    pub radius: f64,
}

impl Plane {
    /// Signed distance from the plane within the reach, −1 outside it.
    fn side(&self, p: Vec3) -> f64 {
        let d = p.as_dvec3() - self.origin;
        if d.length_squared() > self.radius * self.radius { -1.0 } else { d.dot(self.normal) }
    }
}

/// How far along the upper arm's axis its cut lies, beyond the shoulder joint, metres.
const ARM_CUT: f64 = 0.1;

/// The reach of the arm's cut beyond the farthest upper-arm skin near its plane (the arm's section,
/// not the flank), metres; at least [`ARM_REACH_MIN`].
const ARM_MARGIN: f64 = 0.02;
const ARM_REACH_MIN: f64 = 0.1;

/// The planes of the torso of a bound figure (its skeleton naming the figure's bones, bind pose, and its
/// mesh `mesh`): per side one across the upper arm, [`ARM_CUT`] beyond the shoulder joint and square to
/// the arm, reaching [`ARM_MARGIN`] beyond the farthest skin within 1.5 cm of it that is mostly the upper
/// arm's (a heavy arm is thicker than a light one), one level with the hip joints, one 1 cm above the neck
/// bone's head. `None` when a bone is missing.
pub fn planes(skel: &Skeleton, rig: &Rig, mesh: &TorsoMesh) -> Option<Vec<Plane>> {
    let world = skel.pose_world(&rig.rest_pose());
    let at = |name: &str| skel.find(name).map(|i| world[i].translation);
    let mut out = Vec::new();
    for side in ["l", "r"] {
        let bone = skel.find(&format!("upperarm_{side}"))? as u16;
        let (s, e) = (at(&format!("upperarm_{side}"))?, at(&format!("lowerarm_{side}"))?);
        let axis = (e - s).normalize();
        let origin = s + axis * ARM_CUT;
        let reach = mesh
            .positions
            .iter()
            .zip(mesh.joints.iter().zip(&mesh.weights))
            .filter(|(_, (js, ws))| (0..4).any(|k| js[k] == bone && ws[k] >= 0.5))
            .map(|(p, _)| p.as_dvec3() - origin)
            .filter(|d| d.dot(axis).abs() < 0.015)
            .map(|d| (d - axis * d.dot(axis)).length())
            .fold(0.0, f64::max);
        out.push(Plane { origin, normal: axis, radius: (reach + ARM_MARGIN).max(ARM_REACH_MIN) });
    }
    let hips = (at("thigh_l")?.y + at("thigh_r")?.y) / 2.0;
    out.push(Plane { origin: DVec3::new(0.0, hips, 0.0), normal: DVec3::NEG_Y, radius: f64::INFINITY });
    out.push(Plane { origin: at("neck")? + DVec3::new(0.0, 0.01, 0.0), normal: DVec3::Y, radius: f64::INFINITY });
    Some(out)
}

/// The mesh's part on the kept side of every plane, its largest connected piece only, each opening
/// capped in its plane round its centroid ([`triangulate`]; flat normals, the cap's UVs a planar projection into the corner
/// `[0, 0.05]²` of the texture), weights kept (a cap centre takes its rim's mean, the four largest).
pub fn cut(mesh: &TorsoMesh, planes: &[Plane]) -> TorsoMesh {
    let mut m = mesh.clone();
    for p in planes {
        m = clip(&m, p);
    }
    m = largest_piece(&m);
    for p in planes {
        cap(&mut m, p);
    }
    m
}

/// Positions as welding keys (bit patterns).
fn key(p: Vec3) -> [u32; 3] {
    p.to_array().map(f32::to_bits)
}

/// Clips the mesh by one plane (no cap).
fn clip(mesh: &TorsoMesh, plane: &Plane) -> TorsoMesh {
    let mut m = mesh.clone();
    for p in &mut m.positions {
        let d = plane.side(*p);
        if d.abs() < SNAP {
            *p = (p.as_dvec3() - plane.normal * d).as_vec3();
        }
    }
    let side: Vec<f64> = m.positions.iter().map(|p| plane.side(*p)).map(|d| if d.abs() < 1e-7 { 0.0 } else { d }).collect();
    let mut out = TorsoMesh { positions: Vec::new(), normals: Vec::new(), uvs: Vec::new(), indices: Vec::new(), joints: Vec::new(), weights: Vec::new() };
    let mut kept: HashMap<u32, u32> = HashMap::new();
    let mut crossing: HashMap<(u32, u32), u32> = HashMap::new();
    let mut keep = |out: &mut TorsoMesh, i: u32| -> u32 { *kept.entry(i).or_insert_with(|| push_vertex(out, &m, i as usize, None)) };
    for t in m.indices.chunks_exact(3) {
        let d = [side[t[0] as usize], side[t[1] as usize], side[t[2] as usize]];
        if d.iter().all(|&x| x >= 0.0) {
            continue;
        }
        // Sutherland–Hodgman on the triangle: the kept polygon, vertices as new indices.
        let mut poly: Vec<u32> = Vec::with_capacity(4);
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let (da, db) = (d[k], d[(k + 1) % 3]);
            if da <= 0.0 {
                poly.push(keep(&mut out, a));
            }
            if (da < 0.0 && db > 0.0) || (da > 0.0 && db < 0.0) {
                // Endpoints ordered by position so twins split at a UV seam get the same point.
                let (lo, hi, dl, dh) = if key(m.positions[a as usize]) <= key(m.positions[b as usize]) { (a, b, da, db) } else { (b, a, db, da) };
                let s = dl / (dl - dh);
                let idx = *crossing.entry((lo, hi)).or_insert_with(|| push_vertex(&mut out, &m, lo as usize, Some((hi as usize, s))));
                poly.push(idx);
            }
        }
        for k in 1..poly.len().saturating_sub(1) {
            out.indices.extend([poly[0], poly[k], poly[k + 1]]);
        }
    }
    out
}

/// Appends vertex `i` of `m` (or its mix with vertex `j` at fraction `s`) to `out`; its index.
fn push_vertex(out: &mut TorsoMesh, m: &TorsoMesh, i: usize, mix: Option<(usize, f64)>) -> u32 {
    let n = out.positions.len() as u32;
    match mix {
        None => {
            out.positions.push(m.positions[i]);
            out.normals.push(m.normals[i]);
            if !m.uvs.is_empty() {
                out.uvs.push(m.uvs[i]);
            }
            out.joints.push(m.joints[i]);
            out.weights.push(m.weights[i]);
        }
        Some((j, s)) => {
            let sf = s as f32;
            out.positions.push((m.positions[i].as_dvec3() * (1.0 - s) + m.positions[j].as_dvec3() * s).as_vec3());
            out.normals.push((m.normals[i] * (1.0 - sf) + m.normals[j] * sf).normalize_or(m.normals[i]));
            if !m.uvs.is_empty() {
                let (a, b) = (m.uvs[i], m.uvs[j]);
                out.uvs.push([a[0] * (1.0 - sf) + b[0] * sf, a[1] * (1.0 - sf) + b[1] * sf]);
            }
            let mut inf = Vec::new();
            for (w, v) in [(1.0 - s, i), (s, j)] {
                for k in 0..4 {
                    if m.weights[v][k] > 0.0 {
                        add(&mut inf, m.joints[v][k], w * f64::from(m.weights[v][k]));
                    }
                }
            }
            let (js, ws) = top_four(inf);
            out.joints.push(js);
            out.weights.push(ws);
        }
    }
    n
}

fn add(inf: &mut Vec<(u16, f64)>, j: u16, w: f64) {
    match inf.iter_mut().find(|x| x.0 == j) {
        Some(x) => x.1 += w,
        None => inf.push((j, w)),
    }
}

/// The four largest influences, renormalized (ties by joint index, so the result is deterministic).
fn top_four(mut inf: Vec<(u16, f64)>) -> ([u16; 4], [f32; 4]) {
    inf.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    inf.truncate(4);
    let total: f64 = inf.iter().map(|x| x.1).sum::<f64>().max(1e-12);
    let (mut js, mut ws) = ([0u16; 4], [0f32; 4]);
    for (k, (j, w)) in inf.iter().enumerate() {
        js[k] = *j;
        ws[k] = (*w / total) as f32;
    }
    (js, ws)
}

/// Welded vertex ids (bit-identical positions are one).
fn welded(m: &TorsoMesh) -> Vec<u32> {
    let mut id: HashMap<[u32; 3], u32> = HashMap::new();
    m.positions
        .iter()
        .map(|p| {
            let n = id.len() as u32;
            *id.entry(key(*p)).or_insert(n)
        })
        .collect()
}

/// The largest connected piece (by area, over welded vertices), unused vertices dropped.
fn largest_piece(m: &TorsoMesh) -> TorsoMesh {
    let w = welded(m);
    let count = w.iter().copied().max().map_or(0, |x| x as usize + 1);
    let mut parent: Vec<usize> = (0..count).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for t in m.indices.chunks_exact(3) {
        let r = find(&mut parent, w[t[0] as usize] as usize);
        for &v in &t[1..] {
            let s = find(&mut parent, w[v as usize] as usize);
            parent[s] = r;
        }
    }
    let mut area: HashMap<usize, f64> = HashMap::new();
    for t in m.indices.chunks_exact(3) {
        let [a, b, c] = [t[0], t[1], t[2]].map(|i| m.positions[i as usize].as_dvec3());
        *area.entry(find(&mut parent, w[t[0] as usize] as usize)).or_default() += (b - a).cross(c - a).length();
    }
    let Some(best) = area.iter().max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(a.0))).map(|x| *x.0) else { return m.clone() };
    let mut out = TorsoMesh { uvs: Vec::new(), ..TorsoMesh::default() };
    let mut new_of: HashMap<u32, u32> = HashMap::new();
    for t in m.indices.chunks_exact(3) {
        if find(&mut parent, w[t[0] as usize] as usize) != best {
            continue;
        }
        for &v in t {
            let idx = *new_of.entry(v).or_insert_with(|| push_vertex(&mut out, m, v as usize, None));
            out.indices.push(idx);
        }
    }
    out
}

/// Caps the openings lying in `plane`: each boundary loop (welded) whose points all lie on it gets a
/// fan of new vertices round its centroid.
fn cap(m: &mut TorsoMesh, plane: &Plane) {
    let w = welded(m);
    // Directed edges of the triangles over welded ids; a boundary edge has no reverse.
    let mut count: HashMap<(u32, u32), (u32, u32)> = HashMap::new();
    for t in m.indices.chunks_exact(3) {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            count.insert((w[a as usize], w[b as usize]), (a, b));
        }
    }
    let mut next: HashMap<u32, (u32, u32, u32)> = HashMap::new(); // welded a -> (welded b, vertex a, vertex b)
    let mut starts: Vec<u32> = Vec::new();
    for (&(a, b), &(va, vb)) in &count {
        let on = |v: u32| plane.side(m.positions[v as usize]).abs() < 1e-5;
        if !count.contains_key(&(b, a)) && on(va) && on(vb) {
            next.insert(a, (b, va, vb));
            starts.push(a);
        }
    }
    starts.sort_unstable();
    let mut done: std::collections::HashSet<u32> = std::collections::HashSet::new();
    for s in starts {
        if done.contains(&s) {
            continue;
        }
        let mut rim: Vec<(u32, u32)> = Vec::new(); // (vertex a, vertex b) of each boundary edge
        let mut at = s;
        while done.insert(at) {
            let Some(&(b, va, vb)) = next.get(&at) else { break };
            rim.push((va, vb));
            at = b;
        }
        if rim.len() < 3 || at != s {
            continue;
        }
        fan(m, plane, &rim);
    }
}

/// One cap: the rim's points (copied with the plane's normal) and their centroid, triangulated in the
/// plane ([`triangulate`]: the constrained Delaunay triangulation of the rim with the centroid inside it,
/// a fan round the centroid where the rim is star-shaped about it, no sliver where it runs nearly radially).
fn fan(m: &mut TorsoMesh, plane: &Plane, rim: &[(u32, u32)]) {
    let centre = rim.iter().map(|e| m.positions[e.0 as usize].as_dvec3()).sum::<DVec3>() / rim.len() as f64;
    let n = plane.normal.as_vec3();
    let (u_axis, v_axis) = {
        let u = if plane.normal.y.abs() < 0.9 { DVec3::Y.cross(plane.normal) } else { DVec3::X.cross(plane.normal) }.normalize();
        (u, plane.normal.cross(u))
    };
    let uv_of = |p: DVec3| {
        let d = p - centre;
        [(0.025 + 0.1 * d.dot(u_axis)).clamp(0.0, 0.05) as f32, (0.025 + 0.1 * d.dot(v_axis)).clamp(0.0, 0.05) as f32]
    };
    let has_uv = !m.uvs.is_empty();
    let mut inf = Vec::new();
    for &(a, _) in rim {
        for k in 0..4 {
            if m.weights[a as usize][k] > 0.0 {
                add(&mut inf, m.joints[a as usize][k], f64::from(m.weights[a as usize][k]));
            }
        }
    }
    // The cap runs the rim backwards (the kept surface runs a → b): counter-clockwise seen along the
    // plane's normal, in the plane's (u, v) axes.
    let order: Vec<u32> = rim.iter().rev().map(|e| e.0).collect();
    let flat = |v: u32| {
        let d = m.positions[v as usize].as_dvec3() - centre;
        DVec2::new(d.dot(u_axis), d.dot(v_axis))
    };
    let mut poly: Vec<DVec2> = order.iter().map(|&v| flat(v)).collect();
    let mut order = order;
    let area: f64 = (0..poly.len()).map(|i| poly[i].perp_dot(poly[(i + 1) % poly.len()])).sum();
    if area < 0.0 {
        poly.reverse();
        order.reverse();
    }
    let tris = triangulate(&poly, Some(DVec2::ZERO));
    let mut copy_of: HashMap<usize, u32> = HashMap::new();
    let mut vertex = |k: usize, m: &mut TorsoMesh| -> u32 {
        *copy_of.entry(k).or_insert_with(|| {
            let i = m.positions.len() as u32;
            let (p, js, ws) = if k < order.len() {
                let v = order[k] as usize;
                (m.positions[v], m.joints[v], m.weights[v])
            } else {
                let (cj, cw) = top_four(inf.clone());
                (centre.as_vec3(), cj, cw)
            };
            m.positions.push(p);
            m.normals.push(n);
            if has_uv {
                m.uvs.push(uv_of(p.as_dvec3()));
            }
            m.joints.push(js);
            m.weights.push(ws);
            i
        })
    };
    for t in tris {
        let [a, b, c] = t.map(|k| vertex(k, m));
        m.indices.extend([a, b, c]);
    }
}

/// A triangulation of the simple polygon `poly` (2-D, counter-clockwise) with the extra interior point
/// `extra` (when it lies inside): ear clipping, the point inserted into the triangle that holds it, then
/// edges flipped until every interior edge is locally Delaunay (the polygon's edges stay). Triangles are
/// counter-clockwise, over indices into `poly` followed by `extra` (index `poly.len()`).
fn triangulate(poly: &[DVec2], extra: Option<DVec2>) -> Vec<[usize; 3]> {
    let n = poly.len();
    let mut pts = poly.to_vec();
    let cross = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    let mut left: Vec<usize> = (0..n).collect();
    let mut tris: Vec<[usize; 3]> = Vec::with_capacity(n);
    while left.len() > 3 {
        let m = left.len();
        let mut best: Option<(f64, usize)> = None;
        for k in 0..m {
            let (a, b, c) = (left[(k + m - 1) % m], left[k], left[(k + 1) % m]);
            if cross(pts[a], pts[b], pts[c]) <= 0.0 {
                continue;
            }
            let inside = left.iter().any(|&q| {
                q != a
                    && q != b
                    && q != c
                    && cross(pts[a], pts[b], pts[q]) >= 0.0
                    && cross(pts[b], pts[c], pts[q]) >= 0.0
                    && cross(pts[c], pts[a], pts[q]) >= 0.0
            });
            if inside {
                continue;
            }
            let q = min_angle_2d(pts[a], pts[b], pts[c]);
            if best.is_none_or(|(bq, _)| q > bq) {
                best = Some((q, k));
            }
        }
        // A polygon always has an ear; with rounding none may pass: clip the first convex-most vertex.
        let k = best.map_or(0, |b| b.1);
        tris.push([left[(k + m - 1) % m], left[k], left[(k + 1) % m]]);
        left.remove(k);
    }
    tris.push([left[0], left[1], left[2]]);
    if let Some(c) = extra
        && let Some(t) = tris.iter().position(|t| (0..3).all(|e| cross(pts[t[e]], pts[t[(e + 1) % 3]], c) > 0.0))
    {
        pts.push(c);
        let [a, b, d] = tris.swap_remove(t);
        tris.extend([[a, b, n], [b, d, n], [d, a, n]]);
    }
    // Lawson flips: an interior edge a-b of triangles (a, b, c) and (b, a, d) flips to c-d when d lies
    // inside the circumcircle of (a, b, c) and the quadrilateral is convex.
    let boundary = |a: usize, b: usize| a < n && b < n && ((a + 1) % n == b || (b + 1) % n == a);
    for _ in 0..4 * n * n {
        let mut flipped = false;
        'search: for i in 0..tris.len() {
            for e in 0..3 {
                let (a, b, c) = (tris[i][e], tris[i][(e + 1) % 3], tris[i][(e + 2) % 3]);
                if boundary(a, b) {
                    continue;
                }
                let Some((j, f)) = tris.iter().enumerate().find_map(|(j, t)| (0..3).find(|&f| t[f] == b && t[(f + 1) % 3] == a).map(|f| (j, f))) else {
                    continue;
                };
                let d = tris[j][(f + 2) % 3];
                let convex = cross(pts[c], pts[a], pts[d]) > 0.0 && cross(pts[d], pts[b], pts[c]) > 0.0;
                if convex && in_circle(pts[a], pts[b], pts[c], pts[d]) {
                    tris[i] = [c, a, d];
                    tris[j] = [d, b, c];
                    flipped = true;
                    break 'search;
                }
            }
        }
        if !flipped {
            break;
        }
    }
    tris
}

/// Whether `d` lies strictly inside the circumcircle of the counter-clockwise triangle (a, b, c).
fn in_circle(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let (a, b, c) = (a - d, b - d, c - d);
    let det = (a.length_squared()) * b.perp_dot(c) - (b.length_squared()) * a.perp_dot(c) + (c.length_squared()) * a.perp_dot(b);
    det > 1e-18
}

/// The smallest corner angle of a 2-D triangle, radians.
fn min_angle_2d(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    let ang = |o: DVec2, p: DVec2, q: DVec2| (p - o).angle_to(q - o).abs();
    ang(a, b, c).min(ang(b, c, a)).min(ang(c, a, b))
}

/// The skeleton's vertebral chain alone (`sacrum`, the joints, `head`; placed as in `skel`) and the
/// mesh's weights moved from every further bone onto the chain node it hangs from.
pub fn chain_only(skel: &Skeleton, mesh: &TorsoMesh) -> (Skeleton, TorsoMesh) {
    let keep = skel.head() + 1;
    let chain = |mut k: usize| {
        while k >= keep {
            match skel.parents[k] {
                Some(p) => k = p,
                None => return 0,
            }
        }
        k
    };
    let mut s = skel.clone();
    s.names.truncate(keep);
    s.parents.truncate(keep);
    s.offsets.truncate(keep);
    s.extra_rotations.clear();
    let mut m = mesh.clone();
    for (js, ws) in m.joints.iter_mut().zip(m.weights.iter_mut()) {
        let mut inf = Vec::new();
        for k in 0..4 {
            if ws[k] > 0.0 {
                add(&mut inf, chain(js[k] as usize) as u16, f64::from(ws[k]));
            }
        }
        (*js, *ws) = top_four(inf);
    }
    (s, m)
}
