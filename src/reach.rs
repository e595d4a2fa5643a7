//! Reach: the Bendspine target (flexion, axial, lateral sums) that brings a site (`head` or a joint) as
//! close as possible to a point. Bendspine keeps shaping the spine; reach only chooses the three sums,
//! by a coarse grid over what the active range can reach and Levenberg–Marquardt from its best points
//! (docs/design/extensions.md, "Reach"). Points are world metres in the skeleton's frame (glTF axes, the floor at
//! y = 0), as `trace` writes them. An optional orientation goal asks the site to face a direction as well.

use glam::DVec3;

use crate::bend::{BendParams, BendResult, bend};
use crate::error::{Error, FieldPath, Kind, Problem, Result, Source};
use crate::pose::Skeleton;
use crate::rig::{Angles, Dof, Rig};

/// Distance, metres, below which the search stops (a tenth of a millimetre).
pub const REACH_STOP: f64 = 1e-4;

/// Grid points per DOF of the first, coarse search.
const GRID: usize = 7;

/// Best grid points refined by Levenberg–Marquardt.
const STARTS: usize = 8;

/// Grid points refined at most, when the first [`STARTS`] leave the site farther than [`REACH_STOP`].
const MAX_STARTS: usize = 32;

/// Metres of position that one radian of facing error weighs in the search when an orientation goal
/// is given (0.1 m: a degree counts as 1.75 mm, about what it moves a point a hand's breadth away).
pub const ORIENT_WEIGHT: f64 = 0.1;

/// A site's facing direction: its frame's +Z (the way the figure faces at rest), world axes.
pub const FACING: DVec3 = DVec3::Z;

/// The outcome of a reach.
#[derive(Clone, Debug, PartialEq)]
pub struct Reach {
    /// Name of the site (`head` or the joint's name).
    pub site_name: String,
    /// The Bendspine target chosen, degrees.
    pub target: Angles,
    /// The bend of that target (its pose, sums and reached flags).
    pub bend: BendResult,
    /// Where the site ends, world metres.
    pub site: DVec3,
    /// The point asked for, world metres.
    pub to: DVec3,
    /// Distance left between the site and the point, metres.
    pub distance: f64,
    /// Bends evaluated by the search.
    pub evaluations: usize,
    /// The site's facing direction at the end (its frame's +Z, world, unit).
    pub facing: DVec3,
    /// Angle left, degrees, between `facing` and the orientation goal; `None` without one.
    pub angle: Option<f64>,
}

/// The skeleton node of a site name: `head`, or a joint by name or index (`sacrum` never moves, so it is
/// not a site one can reach with). The problem sits at the path `site`.
pub fn site_node(rig: &Rig, skel: &Skeleton, name: &str) -> std::result::Result<(usize, String), Problem> {
    if name.trim().eq_ignore_ascii_case("head") {
        return Ok((skel.head(), "head".into()));
    }
    let j = rig.joint_index(name).map_err(|p| p.under(&FieldPath::from("site")))?;
    Ok((skel.node_of_joint(j), rig.joints[j].name.clone()))
}

/// What a reach asks for: a site (see [`site_node`]) at a point, optionally facing a direction, and
/// optionally a target to try first.
#[derive(Clone, Debug, PartialEq)]
pub struct Goal {
    /// Site name: `head`, or a joint by name or index.
    pub site: String,
    /// The point the site is to reach, world metres.
    pub to: DVec3,
    /// A direction (world, any length but zero) the site's facing direction ([`FACING`] of its frame)
    /// is to point along as well; `None` for the point alone.
    pub orient: Option<DVec3>,
    /// A target, degrees, refined first: when it alone comes within [`REACH_STOP`], the grid search is
    /// skipped (a clip's key reuses its neighbour's answer this way).
    pub seed: Option<Angles>,
}

impl Goal {
    /// The goal of bringing `site` to the point `to` (world metres), with no orientation and no seed.
    pub fn point(site: impl Into<String>, to: DVec3) -> Self {
        Self { site: site.into(), to, orient: None, seed: None }
    }

    /// The same goal, the site facing along `orient` as well (`None` keeps the point alone).
    pub fn facing(self, orient: Option<DVec3>) -> Self {
        Self { orient, ..self }
    }

    /// The same goal, trying the target `seed` (degrees) first.
    pub fn seeded(self, seed: Angles) -> Self {
        Self { seed: Some(seed), ..self }
    }
}

/// A residual of the search: the site's offset from the point (metres), then the weighted facing error.
type Residual = [f64; 6];

fn norm(r: &Residual) -> f64 {
    r.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// Finds the target that brings the goal's site closest to its point for a bend of `rig` from
/// `current` with `params` (its range, initiator, resistance, zero interpolation and extensions; its
/// target is ignored). With an orientation the search minimises `|site − to|² + (ORIENT_WEIGHT ·
/// angle)²` (angle in radians, as the chord `|facing − orient|`), so with three sums for five
/// conditions it finds the pose meeting both where one exists and the best compromise otherwise;
/// [`Reach::angle`] reports what is left. Errors name `source`'s `site`, `to` or `orient` when they
/// are unusable.
pub fn reach(rig: &Rig, current: &[Angles], params: &BendParams, goal: &Goal, source: impl Into<Source>) -> Result<Reach> {
    let source = source.into();
    let skel = Skeleton::from_rig(rig);
    let (node, site_name) = site_node(rig, &skel, &goal.site).map_err(|p| Error::Invalid { input: source.clone(), problems: vec![p] })?;
    let to = goal.to;
    if !to.is_finite() {
        return Err(Error::at(source, "to", Kind::NotFinite, "is not a finite point; give X,Y,Z in metres"));
    }
    let orient = match goal.orient {
        Some(o) if !(o.is_finite() && o.length() > 1e-12) => {
            return Err(Error::at(source, "orient", Kind::OutOfRange, "is not a direction; give X,Y,Z not all zero, e.g. 0,0,1 to face forward"));
        }
        o => o.map(|o| o.normalize()),
    };
    let mut p = params.clone();
    p.ext.free_axial = false;
    p.target = crate::rig::sums(current);
    p.validate(rig.len(), source.clone())?;
    let (lo, hi) = target_box(rig, current, &p);
    let mut evals = 0usize;
    let mut eval = |x: [f64; 3]| -> Result<(Residual, BendResult)> {
        evals += 1;
        let mut q = p.clone();
        q.target = Angles::from_array(x);
        let r = bend(rig, current, &q)?;
        let world = skel.pose_world(&r.joints)[node];
        let d = world.translation - to;
        let f = orient.map_or(DVec3::ZERO, |o| (world.matrix3 * FACING - o) * ORIENT_WEIGHT);
        Ok(([d.x, d.y, d.z, f.x, f.y, f.z], r))
    };
    let seeded = match goal.seed {
        Some(seed) => Some(refine(&mut eval, [0, 1, 2].map(|d| seed.to_array()[d].clamp(lo[d], hi[d])), lo, hi)?).filter(|(d, _)| *d <= REACH_STOP),
        None => None,
    };
    let best = match seeded {
        Some((_, x)) => x,
        None => search(&mut eval, crate::rig::sums(current).to_array(), lo, hi)?,
    };
    let (_, r) = eval(best)?;
    let world = skel.pose_world(&r.joints)[node];
    let facing = (world.matrix3 * FACING).normalize();
    let site = world.translation;
    Ok(Reach {
        site_name,
        target: Angles::from_array(best),
        site,
        to,
        distance: (site - to).length(),
        bend: r,
        evaluations: evals,
        facing,
        angle: orient.map(|o| facing.dot(o).clamp(-1.0, 1.0).acos().to_degrees()),
    })
}

/// The box of targets (degrees, per DOF) a bend with `p`'s active range can reach from `current`: the
/// joints inside the range span their limits, the others stay where they are.
fn target_box(rig: &Rig, current: &[Angles], p: &BendParams) -> ([f64; 3], [f64; 3]) {
    let (a, b) = p.range();
    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    for d in Dof::ALL {
        for (i, j) in rig.joints.iter().enumerate() {
            let [l, h] = if i >= a && i <= b { j.limits[d] } else { [current[i][d]; 2] };
            lo[d as usize] += l;
            hi[d as usize] += h;
        }
    }
    (lo, hi)
}

/// The global search: the current sums `now` and a coarse grid over `[lo, hi]`, then Levenberg–Marquardt
/// from the best [`STARTS`] points and, while none has come within [`REACH_STOP`], further ones up to
/// [`MAX_STARTS`] (a point out of reach costs those refinements, a reachable one rarely needs them).
/// Returns the best target found.
fn search(eval: &mut impl FnMut([f64; 3]) -> Result<(Residual, BendResult)>, now: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> Result<[f64; 3]> {
    let at = |d: usize, k: usize| if GRID > 1 { lo[d] + (hi[d] - lo[d]) * k as f64 / (GRID - 1) as f64 } else { lo[d] };
    let mut seeds: Vec<(f64, [f64; 3])> = Vec::with_capacity(GRID * GRID * GRID + 1);
    let start = [0, 1, 2].map(|d| now[d].clamp(lo[d], hi[d]));
    seeds.push((norm(&eval(start)?.0), start));
    for i in 0..GRID {
        for j in 0..GRID {
            for k in 0..GRID {
                let x = [at(0, i), at(1, j), at(2, k)];
                seeds.push((norm(&eval(x)?.0), x));
            }
        }
    }
    seeds.sort_by(|u, v| u.0.total_cmp(&v.0));
    let mut best = seeds[0];
    for (n, &(_, x0)) in seeds.iter().take(MAX_STARTS).enumerate() {
        if n >= STARTS && best.0 <= REACH_STOP {
            break;
        }
        let (d, x) = refine(eval, x0, lo, hi)?;
        if d < best.0 {
            best = (d, x);
        }
        if best.0 <= REACH_STOP {
            break;
        }
    }
    Ok(best.1)
}

/// Levenberg–Marquardt on the residual (`site − to`, then the weighted facing error) over the box
/// `[lo, hi]` (central differences), from `x`; returns the best residual norm and target found.
fn refine(eval: &mut impl FnMut([f64; 3]) -> Result<(Residual, BendResult)>, mut x: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> Result<(f64, [f64; 3])> {
    let dot = |a: &Residual, b: &Residual| a.iter().zip(b).map(|(u, v)| u * v).sum::<f64>();
    let mut r = eval(x)?.0;
    let mut lambda = 1e-3;
    for _ in 0..80 {
        if norm(&r) <= REACH_STOP {
            break;
        }
        // Jacobian columns (metres per degree), one-sided at the box's faces.
        let mut jac = [[0.0; 6]; 3];
        for d in 0..3 {
            let span = hi[d] - lo[d];
            if span <= 0.0 {
                continue;
            }
            let h = 1e-4 * span.max(1.0);
            let (mut up, mut dn) = (x, x);
            up[d] = (x[d] + h).min(hi[d]);
            dn[d] = (x[d] - h).max(lo[d]);
            if up[d] - dn[d] <= 0.0 {
                continue;
            }
            let (ru, rd) = (eval(up)?.0, eval(dn)?.0);
            jac[d] = std::array::from_fn(|k| (ru[k] - rd[k]) / (up[d] - dn[d]));
        }
        // Normal equations (JᵀJ + λ·diag) δ = −Jᵀr.
        let mut m = [[0.0; 3]; 3];
        let mut g = [0.0; 3];
        for i in 0..3 {
            g[i] = -dot(&jac[i], &r);
            for k in 0..3 {
                m[i][k] = dot(&jac[i], &jac[k]);
            }
        }
        let mut improved = false;
        for _ in 0..12 {
            let mut a = m;
            for (i, row) in a.iter_mut().enumerate() {
                row[i] += lambda * m[i][i].max(1e-12) + 1e-15;
            }
            let Some(delta) = solve3(a, g) else { break };
            let y = [0, 1, 2].map(|d| (x[d] + delta[d]).clamp(lo[d], hi[d]));
            let ry = eval(y)?.0;
            if norm(&ry) < norm(&r) {
                x = y;
                r = ry;
                lambda = (lambda / 3.0).max(1e-9);
                improved = true;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    Ok((norm(&r), x))
}

/// Solves the 3×3 system `a·x = b` (Cramer's rule); `None` when singular.
fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    if !d.is_finite() || d.abs() < 1e-300 {
        return None;
    }
    let mut x = [0.0; 3];
    for (c, xc) in x.iter_mut().enumerate() {
        let mut m = a;
        for r in 0..3 {
            m[r][c] = b[r];
        }
        *xc = det(m) / d;
    }
    Some(x)
}
