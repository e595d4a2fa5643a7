//! Mesh-quality measures of a deformed triangle mesh: folds (the angle between the normals of two
//! triangles sharing an edge), self-intersecting triangle pairs and the enclosed volume. Mesh-agnostic:
//! positions and a triangle list, vertices at the same bind position welded (UV seams split vertices).
//! The checks compare a deformed mesh with its bind mesh: a defect counts only where the bind has none.

use std::collections::{HashMap, HashSet};

use glam::{DVec3, Vec3};

/// The angle (degrees) between two adjacent triangles' normals above which the pair is a fold: the
/// surface turns back on itself (at 180° the two triangles lie flat on each other).
pub const FOLD_DEGREES: f64 = 120.0;

/// The connectivity of a triangle mesh, built once from its bind positions and reused for every pose.
#[derive(Clone, Debug)]
pub struct Topology {
    /// Triangles over welded vertex ids.
    tris: Vec<[u32; 3]>,
    /// Pairs of triangles that share an edge (welded), `a < b`.
    adjacent: Vec<(u32, u32)>,
}

/// Each vertex's weld: the lowest index of a vertex at its position, bit for bit (found by sorting
/// the bit patterns).
pub fn weld(positions: &[Vec3]) -> Vec<u32> {
    let mut order: Vec<([u32; 3], u32)> = positions.iter().enumerate().map(|(i, p)| (p.to_array().map(f32::to_bits), i as u32)).collect();
    order.sort_unstable();
    let mut weld = vec![0u32; positions.len()];
    for group in order.chunk_by(|a, b| a.0 == b.0) {
        for &(_, i) in group {
            weld[i as usize] = group[0].1;
        }
    }
    weld
}

/// The defects of a deformed mesh relative to its bind mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Quality {
    /// The largest angle between the normals of two adjacent triangles, degrees.
    pub max_dihedral: f64,
    /// Adjacent pairs turning by more than [`FOLD_DEGREES`] that do not in the bind mesh.
    pub folds: usize,
    /// Intersecting triangle pairs (sharing no vertex) that the bind mesh does not have.
    pub intersections: usize,
    /// Enclosed volume relative to the bind's, minus 1 (0.01 = 1 % larger).
    pub volume_change: f64,
}

impl Topology {
    /// The topology of `indices` (a triangle list) over `positions` (the bind pose, any unit): vertices
    /// with bit-identical positions are one vertex, so split UV seams do not open the surface.
    pub fn new(positions: &[Vec3], indices: &[u32]) -> Topology {
        Topology::welded(&weld(positions), indices)
    }

    /// The topology of `indices` (a triangle list) over vertices welded by `weld` (per vertex, its
    /// weld's vertex, as [`weld`] gives).
    pub fn welded(weld: &[u32], indices: &[u32]) -> Topology {
        let tris: Vec<[u32; 3]> = indices.chunks_exact(3).map(|t| [weld[t[0] as usize], weld[t[1] as usize], weld[t[2] as usize]]).collect();
        // Edges (welded, lower id first) with their triangle, sorted: the triangles of one edge are adjacent.
        let mut edges: Vec<(u64, u32)> = Vec::with_capacity(3 * tris.len());
        for (t, tri) in tris.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                if a != b {
                    edges.push(((u64::from(a.min(b)) << 32) | u64::from(a.max(b)), t as u32));
                }
            }
        }
        edges.sort_unstable();
        let mut adjacent: Vec<(u32, u32)> = Vec::new();
        for ts in edges.chunk_by(|a, b| a.0 == b.0) {
            for i in 0..ts.len() {
                for j in i + 1..ts.len() {
                    adjacent.push((ts[i].1.min(ts[j].1), ts[i].1.max(ts[j].1)));
                }
            }
        }
        adjacent.sort_unstable();
        adjacent.dedup();
        Topology { tris, adjacent }
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    /// Angle (degrees) between the normals of each adjacent pair, in the order of [`Topology::adjacent_pairs`].
    /// `positions` are per original vertex (as given to [`Topology::new`]), deformed. Degenerate
    /// triangles give 0.
    pub fn dihedrals(&self, positions: &[Vec3], indices: &[u32]) -> Vec<f64> {
        let normals = face_normals(positions, indices);
        self.adjacent.iter().map(|&(a, b)| dihedral(normals[a as usize], normals[b as usize])).collect()
    }

    /// The adjacent triangle pairs (triangle numbers in `indices` order, `a < b`).
    pub fn adjacent_pairs(&self) -> &[(u32, u32)] {
        &self.adjacent
    }

    /// The adjacent pairs whose normals turn by more than `limit` degrees.
    pub fn folds(&self, positions: &[Vec3], indices: &[u32], limit: f64) -> Vec<(u32, u32)> {
        self.dihedrals(positions, indices).iter().zip(&self.adjacent).filter(|(d, _)| **d > limit).map(|(_, p)| *p).collect()
    }

    /// Every pair of triangles (triangle numbers, `a < b`) that share no (welded) vertex and intersect,
    /// found with a uniform grid of cells about four times the mean edge length. Touching in a single point
    /// or lying in one plane counts only if an edge pierces the other triangle's interior.
    pub fn intersections(&self, positions: &[Vec3], indices: &[u32]) -> Vec<(u32, u32)> {
        self.intersections_moving(positions, indices, None)
    }

    /// [`Topology::intersections`] without the pairs whose triangles lie in one rigid group (`group`:
    /// per triangle, `Some(g)` when it moves rigidly with the group `g`, e.g. one bone), which cannot
    /// come to intersect when their bind does not.
    pub fn intersections_moving(&self, positions: &[Vec3], indices: &[u32], group: Option<&[Option<u32>]>) -> Vec<(u32, u32)> {
        self.intersections_touching(positions, indices, group, None)
    }

    /// [`Topology::intersections_moving`] restricted to the pairs with at least one triangle marked in
    /// `touching` (per triangle; `None`: every pair), e.g. the triangles that moved since a known state.
    pub fn intersections_touching(&self, positions: &[Vec3], indices: &[u32], group: Option<&[Option<u32>]>, touching: Option<&[bool]>) -> Vec<(u32, u32)> {
        if self.tris.len() < 2 {
            return Vec::new();
        }
        let boxes: Vec<Aabb> = (0..self.tris.len()).map(|t| aabb(&corners(positions, indices, t))).collect();
        let grid = Grid::new(positions, indices, &boxes);
        // With `touching`, only the cells a marked triangle covers can hold a pair to test.
        let spans: Vec<Span> = boxes.iter().map(|b| grid.span(b)).collect();
        let marked = touching.map(|m| grid.marked(spans.iter().zip(m).filter(|(_, m)| **m).map(|(s, _)| s)));
        let keep = |c: u32| marked.as_ref().is_none_or(|m| is_marked(m, c));
        let (start, list) = grid.by_cell(spans.iter().enumerate().map(|(t, s)| (t as u32, s)), keep);
        let cell = CellTest { topology: self, grid: &grid, boxes: &boxes, spans: &spans, positions, indices, group, touching };
        let (mut out, mut sweep) = (Vec::new(), Sweep::default());
        for c in 0..start.len() - 1 {
            if start[c] == start[c + 1] {
                continue;
            }
            cell.pairs(c as u32, list[start[c] as usize..start[c + 1] as usize].iter().copied(), &mut sweep, &mut out);
        }
        out.sort_unstable();
        out
    }

    /// Whether triangles `a` and `b` (triangle numbers) are a pair [`Topology::intersections`] finds at
    /// `positions`: they share no (welded) vertex, their boxes overlap and they intersect. The test of
    /// one pair, without a grid.
    pub fn pair_intersects(&self, positions: &[Vec3], indices: &[u32], a: usize, b: usize) -> bool {
        let (ca, cb) = (corners(positions, indices, a), corners(positions, indices, b));
        !self.share_vertex(a, b) && overlap(&aabb(&ca), &aabb(&cb)) && triangles_intersect(&ca, &cb)
    }

    /// Whether triangles `a` and `b` share a (welded) vertex.
    #[inline(always)]
    fn share_vertex(&self, a: usize, b: usize) -> bool {
        let (ta, tb) = (self.tris[a], self.tris[b]);
        // Without branches: most pairs tested share one (neighbours' boxes overlap).
        ta.iter().fold(false, |any, v| any | (*v == tb[0]) | (*v == tb[1]) | (*v == tb[2]))
    }
}

/// Whether two boxes overlap (touching counts).
#[inline]
fn overlap(a: &Aabb, b: &Aabb) -> bool {
    !(a.0.cmpgt(b.1).any() || b.0.cmpgt(a.1).any())
}

/// The pair tests of one grid cell (see [`Topology::intersections_touching`]).
struct CellTest<'a> {
    topology: &'a Topology,
    grid: &'a Grid,
    boxes: &'a [Aabb],
    /// The cells each box covers.
    spans: &'a [Span],
    positions: &'a [Vec3],
    indices: &'a [u32],
    group: Option<&'a [Option<u32>]>,
    touching: Option<&'a [bool]>,
}

impl CellTest<'_> {
    /// Whether triangles `a < b`, whose boxes overlap, found together in grid cell `key`, intersect
    /// and this cell is where the pair is tested (the one holding the low corner of the boxes'
    /// overlap); pairs sharing a vertex are not tested.
    #[inline(always)]
    fn crosses(&self, key: u32, a: usize, b: usize) -> bool {
        if self.topology.share_vertex(a, b) {
            return false;
        }
        // Cells are monotone in the point, so the overlap's low cell is the larger low cell.
        if self.grid.number(self.spans[a].0.max(self.spans[b].0)) != key {
            return false;
        }
        triangles_intersect(&corners(self.positions, self.indices, a), &corners(self.positions, self.indices, b))
    }

    /// Adds to `out` the intersecting pairs among the triangles `ts` of cell `key` that are tested
    /// there, each pair once (in no particular order). `sweep` is room to gather the cell's boxes in.
    fn pairs(&self, key: u32, ts: impl Iterator<Item = u32>, sweep: &mut Sweep, out: &mut Vec<(u32, u32)>) {
        // The cell's triangles split into the marked ones and the others, each sorted by the low x of
        // its box: a pair needs a marked triangle and overlapping x ranges, so a sweep along x meets
        // only those pairs (a cell can hold hundreds of small triangles, the face's).
        let (marked, others) = (&mut sweep.marked, &mut sweep.others);
        marked.clear();
        others.clear();
        for t in ts {
            let (lo, hi) = self.boxes[t as usize];
            let item = Item { lo, hi, t };
            if self.touching.is_none_or(|m| m[t as usize]) { marked.push(item) } else { others.push(item) }
        }
        if marked.is_empty() {
            return;
        }
        let by_x = |p: &Item, q: &Item| p.lo.x.total_cmp(&q.lo.x).then(p.t.cmp(&q.t));
        marked.sort_unstable_by(by_x);
        others.sort_unstable_by(by_x);
        for (i, p) in marked.iter().enumerate() {
            for q in &marked[i + 1..] {
                if q.lo.x > p.hi.x {
                    break;
                }
                self.test(key, p, q, out);
            }
        }
        // A marked and an other triangle whose x ranges overlap: the one whose range starts first (the
        // marked one on a tie) reaches the other's start.
        let mut k = 0;
        for p in marked.iter() {
            while k < others.len() && others[k].lo.x < p.lo.x {
                k += 1;
            }
            for q in &others[k..] {
                if q.lo.x > p.hi.x {
                    break;
                }
                self.test(key, p, q, out);
            }
        }
        let mut k = 0;
        for q in others.iter() {
            while k < marked.len() && marked[k].lo.x <= q.lo.x {
                k += 1;
            }
            for p in &marked[k..] {
                if p.lo.x > q.hi.x {
                    break;
                }
                self.test(key, p, q, out);
            }
        }
    }

    /// Adds the pair of `p` and `q` to `out` if their boxes overlap, they are not in one rigid group
    /// and they cross, tested in cell `key`.
    #[inline(always)]
    fn test(&self, key: u32, p: &Item, q: &Item, out: &mut Vec<(u32, u32)>) {
        if p.lo.cmpgt(q.hi).any() || q.lo.cmpgt(p.hi).any() {
            return;
        }
        let (a, b) = (p.t.min(q.t) as usize, p.t.max(q.t) as usize);
        if let Some(g) = self.group
            && g[a].is_some()
            && g[a] == g[b]
        {
            return;
        }
        if self.crosses(key, a, b) {
            out.push((a as u32, b as u32));
        }
    }
}

/// A triangle of one cell, for the sweep of [`CellTest::pairs`]: its box and number.
#[derive(Clone, Copy)]
struct Item {
    lo: DVec3,
    hi: DVec3,
    t: u32,
}

/// Room for [`CellTest::pairs`] to gather a cell's marked and other triangles in.
#[derive(Default)]
struct Sweep {
    marked: Vec<Item>,
    others: Vec<Item>,
}

/// The grid cells a box covers: those of its low and high corner, and all between.
type Span = (glam::IVec3, glam::IVec3);

/// A triangle's bounding box (low and high corner).
type Aabb = (DVec3, DVec3);

/// The corners of triangle `t`.
fn corners(positions: &[Vec3], indices: &[u32], t: usize) -> [DVec3; 3] {
    [0, 1, 2].map(|k| positions[indices[3 * t + k] as usize].as_dvec3())
}

fn aabb(c: &[DVec3; 3]) -> Aabb {
    (c[0].min(c[1]).min(c[2]), c[0].max(c[1]).max(c[2]))
}

/// Whether cell `c` is set in a bit set of cells.
fn is_marked(bits: &[u64], c: u32) -> bool {
    bits[c as usize / 64] >> (c % 64) & 1 == 1
}

/// A uniform grid of cubic cells over a mesh's bounding box, about four mean edges long (at most
/// 256 cells along the longest side); points outside fall into the border cells. Which pairs
/// intersect does not depend on the grid, only how fast they are found.
struct Grid {
    lo: DVec3,
    cell: f64,
    dims: glam::IVec3,
}

impl Grid {
    fn new(positions: &[Vec3], indices: &[u32], boxes: &[Aabb]) -> Grid {
        let (lo, hi) = boxes.iter().fold((DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)), |(l, h), b| (l.min(b.0), h.max(b.1)));
        let mean_edge = (0..boxes.len())
            .map(|t| {
                let c = corners(positions, indices, t);
                (c[1] - c[0]).length() + (c[2] - c[1]).length() + (c[0] - c[2]).length()
            })
            .sum::<f64>()
            / (3 * boxes.len()) as f64;
        let cell = (4.0 * mean_edge).max((hi - lo).max_element() / 256.0).max(1e-9);
        Grid { lo, cell, dims: ((hi - lo) / cell).floor().as_ivec3() + 1 }
    }

    fn cell_of(&self, p: DVec3) -> glam::IVec3 {
        // `floor` without the libm call (targets without SSE4.1 have no rounding instruction).
        let floor = |x: f64| {
            let i = x as i32;
            if f64::from(i) > x { i.saturating_sub(1) } else { i }
        };
        let q = (p - self.lo) / self.cell;
        glam::IVec3::new(floor(q.x), floor(q.y), floor(q.z)).clamp(glam::IVec3::ZERO, self.dims - 1)
    }

    fn number(&self, c: glam::IVec3) -> u32 {
        (c.x + self.dims.x * (c.y + self.dims.y * c.z)) as u32
    }

    /// The cells box `b` covers.
    fn span(&self, b: &Aabb) -> Span {
        (self.cell_of(b.0), self.cell_of(b.1))
    }

    /// Calls `f` with the number of each cell of `span`.
    #[inline]
    fn for_cells(&self, (a, z): &Span, mut f: impl FnMut(u32)) {
        for w in a.z..=z.z {
            for y in a.y..=z.y {
                let row = self.number(glam::IVec3::new(a.x, y, w));
                for x in a.x..=z.x {
                    f(row + (x - a.x) as u32);
                }
            }
        }
    }

    /// The `triangles` (number and span) by the cells they cover where `keep` holds, as a counting
    /// sort: those of cell `c` are `list[start[c]..start[c + 1]]`, in the order given.
    fn by_cell<'b>(&self, triangles: impl Iterator<Item = (u32, &'b Span)> + Clone, keep: impl Fn(u32) -> bool) -> (Vec<u32>, Vec<u32>) {
        let n = (self.dims.x * self.dims.y * self.dims.z) as usize;
        let mut start = vec![0u32; n + 1];
        for (_, s) in triangles.clone() {
            self.for_cells(s, |c| {
                if keep(c) {
                    start[c as usize + 1] += 1;
                }
            });
        }
        for c in 0..n {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut list = vec![0u32; start[n] as usize];
        for (t, s) in triangles {
            self.for_cells(s, |c| {
                if keep(c) {
                    list[fill[c as usize] as usize] = t;
                    fill[c as usize] += 1;
                }
            });
        }
        (start, list)
    }

    /// The cells the `spans` cover, as a bit set.
    fn marked<'b>(&self, spans: impl Iterator<Item = &'b Span>) -> Vec<u64> {
        let mut bits = vec![0u64; (self.dims.x * self.dims.y * self.dims.z) as usize / 64 + 1];
        for s in spans {
            self.for_cells(s, |c| bits[c as usize / 64] |= 1 << (c % 64));
        }
        bits
    }
}

/// Intersection tests of a mesh whose triangles stay where they are except the `free` ones, e.g. a
/// pose's plain skinning where only the triangles some shape moves can change: the fixed triangles'
/// boxes and grid cells are found once.
pub struct PinnedGrid {
    grid: Grid,
    boxes: Vec<Aabb>,
    spans: Vec<Span>,
    free: Vec<u32>,
    /// The triangles that are not free, by cell: those of cell `c` are `pinned[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    pinned: Vec<u32>,
}

impl PinnedGrid {
    /// The grid of the mesh at `positions`, whose triangles marked in `free` may move later.
    pub fn new(positions: &[Vec3], indices: &[u32], free: &[bool]) -> PinnedGrid {
        let boxes: Vec<Aabb> = (0..indices.len() / 3).map(|t| aabb(&corners(positions, indices, t))).collect();
        let grid = Grid::new(positions, indices, &boxes);
        let spans: Vec<Span> = boxes.iter().map(|b| grid.span(b)).collect();
        let fixed = spans.iter().enumerate().filter(|(t, _)| !free[*t]).map(|(t, s)| (t as u32, s));
        let (start, pinned) = grid.by_cell(fixed, |_| true);
        let free = (0..free.len() as u32).filter(|&t| free[t as usize]).collect();
        PinnedGrid { grid, boxes, spans, free, start, pinned }
    }

    /// [`Topology::intersections_touching`] of the mesh at `positions`, where the triangles that are
    /// not free must lie where they were given to [`PinnedGrid::new`] and those marked in `touching`
    /// must be free: the same pairs, found without revisiting the fixed triangles.
    pub fn intersections_touching(&mut self, topology: &Topology, positions: &[Vec3], indices: &[u32], touching: &[bool]) -> Vec<(u32, u32)> {
        for &t in &self.free {
            self.boxes[t as usize] = aabb(&corners(positions, indices, t as usize));
            self.spans[t as usize] = self.grid.span(&self.boxes[t as usize]);
        }
        let (boxes, spans) = (&self.boxes, &self.spans);
        debug_assert!(touching.iter().enumerate().all(|(t, m)| !m || self.free.binary_search(&(t as u32)).is_ok()), "a touching triangle is pinned");
        let marked = self.grid.marked(self.free.iter().filter(|&&t| touching[t as usize]).map(|&t| &spans[t as usize]));
        let (free_start, free) = self.grid.by_cell(self.free.iter().map(|&t| (t, &spans[t as usize])), |c| is_marked(&marked, c));
        let mut out: Vec<(u32, u32)> = Vec::new();
        let mut sweep = Sweep::default();
        let cell = CellTest { topology, grid: &self.grid, boxes, spans, positions, indices, group: None, touching: Some(touching) };
        for c in 0..free_start.len() - 1 {
            if !is_marked(&marked, c as u32) {
                continue;
            }
            let free = &free[free_start[c] as usize..free_start[c + 1] as usize];
            let pinned = &self.pinned[self.start[c] as usize..self.start[c + 1] as usize];
            cell.pairs(c as u32, free.iter().chain(pinned).copied(), &mut sweep, &mut out);
        }
        out.sort_unstable();
        out
    }
}

/// The bind mesh's defects, kept to tell new defects from the mesh's own.
#[derive(Clone, Debug)]
pub struct Baseline {
    topology: Topology,
    indices: Vec<u32>,
    folded: HashSet<(u32, u32)>,
    intersecting: HashSet<(u32, u32)>,
    volume: f64,
    rigid: Option<Vec<Option<u32>>>,
}

impl Baseline {
    /// The baseline of a bind mesh (`positions`, triangle list `indices`).
    pub fn new(positions: &[Vec3], indices: &[u32]) -> Baseline {
        let topology = Topology::new(positions, indices);
        let folded = topology.folds(positions, indices, FOLD_DEGREES).into_iter().collect();
        let intersecting = topology.intersections(positions, indices).into_iter().collect();
        Baseline { volume: volume(positions, indices), topology, indices: indices.to_vec(), folded, intersecting, rigid: None }
    }

    /// The same baseline, told which triangles move rigidly together (per triangle, `Some(g)` for
    /// the rigid group `g`, e.g. a bone carrying all three vertices alone): pairs within one group
    /// are not tested for intersection (rigid motion cannot make them cross), which saves time.
    pub fn with_rigid_groups(mut self, group: Vec<Option<u32>>) -> Baseline {
        self.rigid = Some(group);
        self
    }

    /// The topology of the bind mesh.
    pub fn topology(&self) -> &Topology {
        &self.topology
    }

    /// Enclosed volume of the bind mesh, cubic metres for positions in metres.
    pub fn volume(&self) -> f64 {
        self.volume
    }

    /// The defects of the deformed `positions` (same vertices and triangles as the bind mesh) that the
    /// bind mesh does not have, and its volume change.
    pub fn check(&self, positions: &[Vec3]) -> Quality {
        let d = self.topology.dihedrals(positions, &self.indices);
        let max_dihedral = d.iter().copied().fold(0.0, f64::max);
        let folds = d.iter().zip(self.topology.adjacent_pairs()).filter(|(a, p)| **a > FOLD_DEGREES && !self.folded.contains(p)).count();
        let intersections =
            self.topology.intersections_moving(positions, &self.indices, self.rigid.as_deref()).iter().filter(|p| !self.intersecting.contains(p)).count();
        Quality { max_dihedral, folds, intersections, volume_change: volume(positions, &self.indices) / self.volume - 1.0 }
    }

    /// The new folds of `positions`: adjacent pairs (triangle numbers) and their angle, degrees.
    pub fn new_folds(&self, positions: &[Vec3]) -> Vec<((u32, u32), f64)> {
        let d = self.topology.dihedrals(positions, &self.indices);
        d.iter().zip(self.topology.adjacent_pairs()).filter(|(a, p)| **a > FOLD_DEGREES && !self.folded.contains(p)).map(|(a, p)| (*p, *a)).collect()
    }

    /// The new intersecting pairs of `positions` (triangle numbers).
    pub fn new_intersections(&self, positions: &[Vec3]) -> Vec<(u32, u32)> {
        self.new_intersections_touching(positions, None)
    }

    /// [`Baseline::new_intersections`] among the pairs with at least one triangle marked in `touching`
    /// (per triangle; `None`: every pair), e.g. the triangles that moved since a state without any.
    pub fn new_intersections_touching(&self, positions: &[Vec3], touching: Option<&[bool]>) -> Vec<(u32, u32)> {
        let found = self.topology.intersections_touching(positions, &self.indices, self.rigid.as_deref(), touching);
        found.into_iter().filter(|p| !self.intersecting.contains(p)).collect()
    }
}

/// A part of a closed mesh (its triangles whose three vertices are all marked) closed by a fan at each
/// boundary loop, from the loop's vertices to their mean: e.g. the torso of a whole figure, cut where
/// the limbs, neck and head take over, whose volume can then be measured in any pose.
#[derive(Clone, Debug)]
pub struct Region {
    /// The part's triangles, over the mesh's vertices.
    indices: Vec<u32>,
    /// Boundary loops as vertex ids of the mesh (one per welded vertex), each in the order that makes
    /// the fan `(v_{k+1}, v_k, centre)` face outwards.
    loops: Vec<Vec<u32>>,
}

impl Region {
    /// The region of the triangles of `indices` whose vertices are all `inside`, over the bind
    /// `positions` (vertices at one position are welded, so split UV seams do not open it).
    pub fn new(positions: &[Vec3], indices: &[u32], inside: &[bool]) -> Region {
        let mut id_of: HashMap<[u32; 3], u32> = HashMap::new();
        let weld: Vec<u32> = positions.iter().enumerate().map(|(i, p)| *id_of.entry(p.to_array().map(f32::to_bits)).or_insert(i as u32)).collect();
        let tris: Vec<u32> = indices.chunks_exact(3).filter(|t| t.iter().all(|&i| inside[i as usize])).flatten().copied().collect();
        // Directed edges on welded ids; a boundary edge is one whose reverse is not there.
        let mut edges: HashSet<(u32, u32)> = HashSet::new();
        for t in tris.chunks_exact(3) {
            for k in 0..3 {
                edges.insert((weld[t[k] as usize], weld[t[(k + 1) % 3] as usize]));
            }
        }
        let mut next: HashMap<u32, Vec<u32>> = HashMap::new();
        let mut boundary: Vec<(u32, u32)> = edges.iter().copied().filter(|&(a, b)| a != b && !edges.contains(&(b, a))).collect();
        boundary.sort_unstable();
        for &(a, b) in &boundary {
            next.entry(a).or_default().push(b);
        }
        let mut loops = Vec::new();
        for &(a0, _) in &boundary {
            let mut lp = Vec::new();
            let mut a = a0;
            while let Some(b) = next.get_mut(&a).and_then(Vec::pop) {
                lp.push(a);
                a = b;
                if a == a0 {
                    break;
                }
            }
            if lp.len() >= 3 {
                loops.push(lp);
            }
        }
        Region { indices: tris, loops }
    }

    /// The region's own triangles (a triangle list over the mesh's vertices).
    pub fn indices(&self) -> &[u32] {
        &self.indices
    }

    /// Number of boundary loops (capped by fans).
    pub fn loop_count(&self) -> usize {
        self.loops.len()
    }

    /// The closed surface at the mesh's `positions` (any pose): the positions with one centre per loop
    /// appended, and the region's triangles plus the fans.
    pub fn closed(&self, positions: &[Vec3]) -> (Vec<Vec3>, Vec<u32>) {
        let mut p = positions.to_vec();
        let mut idx = self.indices.clone();
        for lp in &self.loops {
            let c = lp.iter().map(|&i| positions[i as usize].as_dvec3()).sum::<DVec3>() / lp.len() as f64;
            let ci = p.len() as u32;
            p.push(c.as_vec3());
            for k in 0..lp.len() {
                idx.extend([lp[(k + 1) % lp.len()], lp[k], ci]);
            }
        }
        (p, idx)
    }

    /// The enclosed volume of the closed region at `positions`, cubic metres for metres.
    pub fn volume(&self, positions: &[Vec3]) -> f64 {
        let (p, idx) = self.closed(positions);
        volume(&p, &idx)
    }
}

/// Signed volume enclosed by a triangle mesh, cubic metres when positions are metres, by the
/// divergence theorem: `V = Σ p₀ · (p₁ × p₂) / 6` over the triangles. Positive for a closed surface
/// wound counter-clockwise seen from outside; meaningful only for a closed surface.
pub fn volume(positions: &[Vec3], indices: &[u32]) -> f64 {
    indices
        .chunks_exact(3)
        .map(|t| {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| positions[i as usize].as_dvec3());
            a.dot(b.cross(c))
        })
        .sum::<f64>()
        / 6.0
}

/// The angle (degrees) between two unit face normals ([`face_normals`]); 0 when either is zero (a
/// degenerate triangle).
pub fn dihedral(na: DVec3, nb: DVec3) -> f64 {
    if na == DVec3::ZERO || nb == DVec3::ZERO { 0.0 } else { na.dot(nb).clamp(-1.0, 1.0).acos().to_degrees() }
}

/// Unit normals of the triangles (zero for a degenerate one).
pub fn face_normals(positions: &[Vec3], indices: &[u32]) -> Vec<DVec3> {
    indices
        .chunks_exact(3)
        .map(|t| {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| positions[i as usize].as_dvec3());
            (b - a).cross(c - a).normalize_or_zero()
        })
        .collect()
}

/// Whether two triangles intersect: some edge of one crosses the other (for triangles not in one plane,
/// the segment where they meet ends on edges, so this finds every crossing).
pub fn triangles_intersect(a: &[DVec3; 3], b: &[DVec3; 3]) -> bool {
    // Each triangle lying clearly on one side of the other's plane (beyond rounding) cannot be crossed
    // by or cross it: Möller's early rejection, which spares most close pairs the six segment tests.
    if one_side(a, b) || one_side(b, a) {
        return false;
    }
    (0..3).any(|k| segment_hits_triangle(a[k], a[(k + 1) % 3], b)) || (0..3).any(|k| segment_hits_triangle(b[k], b[(k + 1) % 3], a))
}

/// Whether the corners of `b` lie strictly on one side of the plane of `a`, by more than a rounding
/// margin (1e-9 of the triangles' size).
fn one_side(a: &[DVec3; 3], b: &[DVec3; 3]) -> bool {
    let n = (a[1] - a[0]).cross(a[2] - a[0]);
    let d = b.map(|p| n.dot(p - a[0]));
    let size = b.iter().chain(a).map(|p| (*p - a[0]).length()).fold(0.0, f64::max);
    let eps = 1e-9 * n.length() * size;
    d.iter().all(|&x| x > eps) || d.iter().all(|&x| x < -eps)
}

/// Whether the segment `p–q` crosses the triangle `t` (Möller–Trumbore, parameters strictly inside).
fn segment_hits_triangle(p: DVec3, q: DVec3, t: &[DVec3; 3]) -> bool {
    let d = q - p;
    let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
    let h = d.cross(e2);
    let det = e1.dot(h);
    let scale = e1.length() * e2.length() * d.length();
    if det.abs() <= 1e-12 * scale {
        return false;
    }
    let inv = 1.0 / det;
    let s = p - t[0];
    let u = inv * s.dot(h);
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let qv = s.cross(e1);
    let v = inv * d.dot(qv);
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    let r = inv * e2.dot(qv);
    (0.0..=1.0).contains(&r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube() -> (Vec<Vec3>, Vec<u32>) {
        let p: Vec<Vec3> = (0..8).map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32)).collect();
        let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        (p, quads.iter().flat_map(|q| [q[0], q[1], q[2], q[0], q[2], q[3]]).collect())
    }

    #[test]
    fn a_cube_has_right_angles_no_intersections_and_unit_volume() {
        let (p, idx) = cube();
        let base = Baseline::new(&p, &idx);
        assert_eq!(base.topology().adjacent_pairs().len(), 18, "12 triangles, 18 edges");
        let d = base.topology().dihedrals(&p, &idx);
        assert!(d.iter().all(|a| a.abs() < 1e-9 || (a - 90.0).abs() < 1e-9), "{d:?}");
        let q = base.check(&p);
        assert_eq!((q.folds, q.intersections), (0, 0));
        assert!((base.volume() - 1.0).abs() < 1e-12 && q.volume_change.abs() < 1e-12);
    }

    #[test]
    fn pushing_a_corner_through_the_cube_folds() {
        let (mut p, idx) = cube();
        let base = Baseline::new(&p, &idx);
        // Vertex 7 (1,1,1) pushed through to the far side: its faces fold over.
        p[7] = Vec3::new(-0.5, -0.4, -0.3);
        let q = base.check(&p);
        assert!(q.folds > 0 && q.max_dihedral > FOLD_DEGREES, "{q:?}");
        assert!(!base.new_folds(&p).is_empty());
    }

    #[test]
    fn two_cubes_moved_into_each_other_intersect() {
        let (p, idx) = cube();
        let mut pos = p.clone();
        pos.extend(p.iter().map(|v| *v + Vec3::new(3.0, 0.0, 0.0)));
        let mut all = idx.clone();
        all.extend(idx.iter().map(|i| i + 8));
        let base = Baseline::new(&pos, &all);
        assert_eq!(base.check(&pos).intersections, 0);
        for v in &mut pos[8..] {
            *v -= Vec3::new(2.5, 0.3, 0.2);
        }
        let q = base.check(&pos);
        assert!(q.intersections >= 4, "{q:?}");
        assert_eq!(q.folds, 0, "moving a whole cube folds nothing");
        assert!(base.new_intersections(&pos).iter().all(|&(a, b)| a < 12 && b >= 12));
    }

    #[test]
    fn a_pinned_grid_finds_the_pairs_of_the_full_test() {
        // Ten cubes of subdivided faces in a row; the even ones stay, the odd ones are free and move
        // through their neighbours step by step. Every step, the pinned grid must find exactly the pairs
        // the full test finds among those with a free triangle marked.
        let (p, idx) = cube();
        let (mut pos, mut all) = (Vec::new(), Vec::new());
        for c in 0..10u32 {
            pos.extend(p.iter().map(|v| *v * 0.9 + Vec3::new(c as f32, 0.0, 0.0)));
            all.extend(idx.iter().map(|i| i + 8 * c));
        }
        let topology = Topology::new(&pos, &all);
        let free: Vec<bool> = (0..all.len() / 3).map(|t| (t / 12) % 2 == 1).collect();
        let mut grid = PinnedGrid::new(&pos, &all, &free);
        let mut found = 0;
        for step in 0..12 {
            for (i, v) in pos.iter_mut().enumerate() {
                if (i / 8) % 2 == 1 {
                    *v += Vec3::new(0.07, 0.01 * (i % 3) as f32, -0.005 * step as f32);
                }
            }
            let touching: Vec<bool> = free.iter().enumerate().map(|(t, f)| *f && (t + step) % 3 != 0).collect();
            let want = topology.intersections_touching(&pos, &all, None, Some(&touching));
            assert_eq!(grid.intersections_touching(&topology, &pos, &all, &touching), want, "step {step}");
            // Both sweeps of the grid's cells meet every pair the test of one pair finds.
            let n = all.len() / 3;
            let every: Vec<(u32, u32)> = (0..n)
                .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
                .filter(|&(a, b)| (touching[a] || touching[b]) && topology.pair_intersects(&pos, &all, a, b))
                .map(|(a, b)| (a as u32, b as u32))
                .collect();
            assert_eq!(want, every, "step {step}");
            found += want.len();
        }
        assert!(found > 20, "the cubes should cross: {found} pairs");
    }

    #[test]
    fn a_region_closed_by_fans_keeps_the_volume_of_a_cut_cube() {
        let (p, idx) = cube();
        // Only the y = 1 vertices inside: the region is that face's two triangles, closed by one flat
        // fan: volume 0.
        let inside: Vec<bool> = p.iter().map(|v| v.y > 0.5).collect();
        let r = Region::new(&p, &idx, &inside);
        assert_eq!((r.indices().len(), r.loop_count()), (6, 1));
        assert!(r.volume(&p).abs() < 1e-12);
        // Everything inside: no loops, the cube's own volume.
        let all = Region::new(&p, &idx, &[true; 8]);
        assert_eq!(all.loop_count(), 0);
        assert!((all.volume(&p) - 1.0).abs() < 1e-12);
        // Drop the two triangles of the z = 0 face: one square loop, closed flat, volume 1 again, with
        // the fan facing out (positive volume).
        let open: Vec<u32> = idx[6..].to_vec();
        let r = Region::new(&p, &open, &[true; 8]);
        assert_eq!(r.loop_count(), 1);
        assert!((r.volume(&p) - 1.0).abs() < 1e-12, "{}", r.volume(&p));
    }

    #[test]
    fn welded_seams_and_crossing_triangles() {
        // Two triangles of one quad, the shared edge's vertices duplicated (a UV seam): still adjacent.
        let p = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0)];
        let t = Topology::new(&p, &[0, 1, 2, 3, 5, 4]);
        assert_eq!(t.adjacent_pairs(), &[(0, 1)]);
        // Folding the second onto the first: 180°.
        let mut f = p.clone();
        f[5] = Vec3::new(0.0, 0.0, 0.0) + Vec3::new(0.2, 0.2, 0.0);
        assert!((t.dihedrals(&f, &[0, 1, 2, 3, 5, 4])[0] - 180.0).abs() < 1e-6);
        let a = [DVec3::ZERO, DVec3::X, DVec3::Y];
        let through = [DVec3::new(0.2, 0.2, -1.0), DVec3::new(0.2, 0.2, 1.0), DVec3::new(0.3, 2.0, 0.0)];
        assert!(triangles_intersect(&a, &through));
        let beside = [DVec3::new(2.0, 0.2, -1.0), DVec3::new(2.0, 0.2, 1.0), DVec3::new(2.1, 2.0, 0.0)];
        assert!(!triangles_intersect(&a, &beside));
    }
}
