//! Neighbour search: a linked-cell grid builds Verlet lists with a skin, rebuilt only
//! when some particle has moved more than half the skin; contact history survives rebuilds.
//!
//! The pair list is a half list in compressed rows: row `i` holds the partners `j > i`
//! sorted by id, so the order of pairs, and hence of every force sum, depends only on
//! the positions, never on the thread count. A transposed index lets each particle gather
//! the forces of the pairs where it is the second member.
//!
//! A kiddo kd-tree was measured against the cell grid for this job (see
//! `benches/README.md`): the grid wins for near-monodisperse beds, so it is the hot path;
//! [`pairs_kdtree`] stays for the benchmark and for generators.

use crate::engine::walls::Wall;
use crate::engine::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Rows processed together by one rayon task during a rebuild.
const ROW_CHUNK: usize = 256;

/// Verlet half list with per-pair contact history.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct VerletList {
    /// Skin distance added to `R_i + R_j` when listing candidate pairs \[m\].
    pub skin: f64,
    /// Row offsets: pairs of particle `i` are `row_start[i]..row_start[i+1]`.
    pub row_start: Vec<u32>,
    /// Partner `j` of each pair (always `j > i`).
    pub partner: Vec<u32>,
    /// Tangential history of each pair (force or displacement, see the contact law).
    pub hist_t: Vec<Vec3>,
    /// Rolling history of each pair (elastic rolling torque).
    pub hist_r: Vec<Vec3>,
    /// Transposed offsets: pairs where `j` is the partner are `col_pair[col_start[j]..col_start[j+1]]`.
    pub col_start: Vec<u32>,
    /// Pair indices listed by partner.
    pub col_pair: Vec<u32>,
    /// Number of rebuilds so far.
    pub builds: u64,
}

/// Sphere–wall candidate list with history, rebuilt with the pair list.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct WallList {
    /// Particle of each entry, ascending.
    pub particle: Vec<u32>,
    /// Wall of each entry.
    pub wall: Vec<u16>,
    /// Per-particle offsets into the entries (`n + 1` values).
    pub start: Vec<u32>,
    /// Tangential history of each entry.
    pub hist_t: Vec<Vec3>,
    /// Rolling history of each entry.
    pub hist_r: Vec<Vec3>,
    /// Wall offsets at the last rebuild \[m\].
    pub ref_offset: Vec<Vec3>,
    /// Of each turned wall ([`Wall::rotation`]) at the last rebuild: its rotation, its
    /// anchor and the largest distance of a particle from that anchor \[m\]; `None`
    /// for walls that do not turn.
    pub ref_turn: Vec<Option<TurnRef>>,
}

/// Where a turned wall stood at the last rebuild ([`WallList::moved`]).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct TurnRef {
    /// Rotation then.
    pub rotation: nalgebra::UnitQuaternion<f64>,
    /// Anchor then \[m\].
    pub anchor: Vec3,
    /// Largest distance of a particle centre from the anchor then \[m\].
    pub reach: f64,
}

/// A counting sort as compressed rows: the indices `0..keys.len()` grouped by key
/// (every key below `n`), ascending within each key. Returns `(start, items)`, the items
/// of key `c` being `items[start[c]..start[c + 1]]` (`n + 1` offsets).
pub fn csr_by_key(keys: &[u32], n: usize) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; n + 1];
    for &c in keys {
        start[c as usize + 1] += 1;
    }
    for k in 0..n {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut items = vec![0u32; keys.len()];
    for (i, &c) in keys.iter().enumerate() {
        items[fill[c as usize] as usize] = i as u32;
        fill[c as usize] += 1;
    }
    (start, items)
}

/// A uniform grid of cells, each at least `cell` wide, over the particles' bounding box.
struct CellGrid {
    lo: Vec3,
    inv: f64,
    dims: [usize; 3],
    /// Offsets into `sorted` of each cell.
    start: Vec<u32>,
    /// Particle indices grouped by cell, ascending inside each cell.
    sorted: Vec<u32>,
}

impl CellGrid {
    fn new(pos: &[Vec3], cell: f64) -> CellGrid {
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for p in pos {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        // Cap the cell count at a few per particle so sparse scenes stay cheap.
        let mut cell = cell;
        let max_cells = (4 * pos.len()).max(64) as f64;
        loop {
            let n: f64 = (0..3)
                .map(|k| ((hi[k] - lo[k]) / cell).floor() + 1.0)
                .product();
            if n <= max_cells {
                break;
            }
            cell *= 1.26;
        }
        let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / cell).floor() as usize) + 1);
        let inv = 1.0 / cell;
        let ncell = dims[0] * dims[1] * dims[2];
        let cell_of: Vec<u32> = pos
            .iter()
            .map(|p| {
                let c = Self::coords(lo, inv, dims, p);
                (c[0] + dims[0] * (c[1] + dims[1] * c[2])) as u32
            })
            .collect();
        let (start, sorted) = csr_by_key(&cell_of, ncell);
        CellGrid {
            lo,
            inv,
            dims,
            start,
            sorted,
        }
    }

    #[inline]
    fn coords(lo: Vec3, inv: f64, dims: [usize; 3], p: &Vec3) -> [usize; 3] {
        [0, 1, 2].map(|k| (((p[k] - lo[k]) * inv) as usize).min(dims[k] - 1))
    }

    /// Call `f(j)` for every particle in the 27 cells around `p`.
    #[inline]
    fn for_each_near(&self, p: &Vec3, mut f: impl FnMut(u32)) {
        let c = Self::coords(self.lo, self.inv, self.dims, p);
        let rng = |k: usize| c[k].saturating_sub(1)..=(c[k] + 1).min(self.dims[k] - 1);
        for z in rng(2) {
            for y in rng(1) {
                let base = self.dims[0] * (y + self.dims[1] * z);
                let xr = rng(0);
                let s = self.start[base + xr.start()] as usize;
                let e = self.start[base + xr.end() + 1] as usize;
                for &j in &self.sorted[s..e] {
                    f(j);
                }
            }
        }
    }
}

/// Candidate pairs `(i, j > i)` with `|x_i − x_j| < R_i + R_j + skin`, as compressed
/// rows sorted by `j`, found with the cell grid. Returns `(row_start, partner)`.
pub fn pairs_cells(pos: &[Vec3], radius: &[f64], skin: f64) -> (Vec<u32>, Vec<u32>) {
    let n = pos.len();
    if n == 0 {
        return (vec![0], Vec::new());
    }
    let rmax = radius.iter().cloned().fold(0.0, f64::max);
    let grid = CellGrid::new(pos, 2.0 * rmax + skin);
    let chunks: Vec<(Vec<u32>, Vec<u32>)> = (0..n)
        .into_par_iter()
        .step_by(ROW_CHUNK)
        .map(|first| {
            let last = (first + ROW_CHUNK).min(n);
            let mut counts = Vec::with_capacity(last - first);
            let mut partners = Vec::new();
            let mut row = Vec::new();
            for i in first..last {
                row.clear();
                let (xi, ri) = (pos[i], radius[i]);
                grid.for_each_near(&xi, |j| {
                    if (j as usize) > i {
                        let cut = ri + radius[j as usize] + skin;
                        if (pos[j as usize] - xi).norm_squared() < cut * cut {
                            row.push(j);
                        }
                    }
                });
                row.sort_unstable();
                counts.push(row.len() as u32);
                partners.extend_from_slice(&row);
            }
            (counts, partners)
        })
        .collect();
    let mut row_start = Vec::with_capacity(n + 1);
    row_start.push(0u32);
    let mut partner = Vec::new();
    for (counts, p) in chunks {
        for c in counts {
            row_start.push(row_start.last().unwrap() + c);
        }
        partner.extend(p);
    }
    (row_start, partner)
}

/// The same candidate pairs as [`pairs_cells`], found with a kiddo kd-tree
/// (`within_unsorted` around each particle). Kept for the benchmark that chose the grid.
pub fn pairs_kdtree(pos: &[Vec3], radius: &[f64], skin: f64) -> (Vec<u32>, Vec<u32>) {
    use kiddo::float::{distance::SquaredEuclidean, kdtree::KdTree};
    let n = pos.len();
    let rmax = radius.iter().cloned().fold(0.0, f64::max);
    let mut tree: KdTree<f64, u64, 3, 32, u32> = KdTree::with_capacity(n.max(1));
    for (i, p) in pos.iter().enumerate() {
        tree.add(&[p.x, p.y, p.z], i as u64);
    }
    let rows: Vec<Vec<u32>> = (0..n)
        .into_par_iter()
        .map(|i| {
            let q = [pos[i].x, pos[i].y, pos[i].z];
            let reach = radius[i] + rmax + skin;
            let mut row: Vec<u32> = tree
                .within_unsorted::<SquaredEuclidean>(&q, reach * reach)
                .into_iter()
                .filter_map(|nb| {
                    let j = nb.item as usize;
                    let cut = radius[i] + radius[j] + skin;
                    (j > i && nb.distance < cut * cut).then_some(j as u32)
                })
                .collect();
            row.sort_unstable();
            row
        })
        .collect();
    let mut row_start = vec![0u32];
    let mut partner = Vec::new();
    for r in rows {
        partner.extend_from_slice(&r);
        row_start.push(partner.len() as u32);
    }
    (row_start, partner)
}

impl VerletList {
    /// An empty list with the given skin \[m\]; call [`VerletList::rebuild`] before use.
    pub fn new(skin: f64) -> Self {
        VerletList {
            skin,
            ..Default::default()
        }
    }

    /// Number of listed pairs.
    pub fn len(&self) -> usize {
        self.partner.len()
    }

    /// True when no pair is listed.
    pub fn is_empty(&self) -> bool {
        self.partner.is_empty()
    }

    /// Rebuild from the current positions, carrying over the history of every pair that
    /// stays listed (a pair that leaves the list has separated, so its history is zero).
    pub fn rebuild(&mut self, pos: &[Vec3], radius: &[f64], keep_rolling: bool) {
        self.rebuild_excluding(pos, radius, keep_rolling, &[]);
    }

    /// [`VerletList::rebuild`], leaving out every pair whose two members are both marked
    /// in `bonded` (membrane nodes: their springs hold them; an empty slice marks none).
    pub fn rebuild_excluding(
        &mut self,
        pos: &[Vec3],
        radius: &[f64],
        keep_rolling: bool,
        bonded: &[bool],
    ) {
        let n = pos.len();
        let (mut row_start, mut partner) = pairs_cells(pos, radius, self.skin);
        if !bonded.is_empty() {
            let mut rs = vec![0u32; n + 1];
            let mut kept = Vec::with_capacity(partner.len());
            for i in 0..n {
                for &j in &partner[row_start[i] as usize..row_start[i + 1] as usize] {
                    if !(bonded[i] && bonded[j as usize]) {
                        kept.push(j);
                    }
                }
                rs[i + 1] = kept.len() as u32;
            }
            row_start = rs;
            partner = kept;
        }
        let mut hist_t = vec![Vec3::zeros(); partner.len()];
        let mut hist_r = if keep_rolling {
            vec![Vec3::zeros(); partner.len()]
        } else {
            Vec::new()
        };
        if self.row_start.len() == n + 1 {
            for i in 0..n {
                let (os, oe) = (self.row_start[i] as usize, self.row_start[i + 1] as usize);
                let (ns, ne) = (row_start[i] as usize, row_start[i + 1] as usize);
                let mut o = os;
                for k in ns..ne {
                    while o < oe && self.partner[o] < partner[k] {
                        o += 1;
                    }
                    if o < oe && self.partner[o] == partner[k] {
                        hist_t[k] = self.hist_t[o];
                        if keep_rolling && !self.hist_r.is_empty() {
                            hist_r[k] = self.hist_r[o];
                        }
                    }
                }
            }
        }
        // Transposed index: pairs grouped by partner, in ascending pair order.
        let (col_start, col_pair) = csr_by_key(&partner, n);
        self.row_start = row_start;
        self.partner = partner;
        self.hist_t = hist_t;
        self.hist_r = hist_r;
        self.col_start = col_start;
        self.col_pair = col_pair;
        self.builds += 1;
    }
}

impl WallList {
    /// How far the surface of wall `w` may have moved since the last rebuild, near any
    /// particle that has travelled at most `travel` since then \[m\]: its offset's
    /// change, or for a turned wall its anchor's change plus the angle turned times the
    /// reach.
    pub fn moved(&self, w: usize, wall: &Wall, travel: f64) -> f64 {
        match (self.ref_turn.get(w).copied().flatten(), &wall.rotation) {
            (Some(t), Some(r)) => {
                let angle = (r * t.rotation.inverse()).angle();
                (wall.anchor() - t.anchor).norm() + angle * (t.reach + travel)
            }
            // A wall that has begun to turn since the rebuild: no bound, rebuild.
            (None, Some(_)) => f64::INFINITY,
            _ => self
                .ref_offset
                .get(w)
                .map_or(0.0, |r| (wall.offset - r).norm()),
        }
    }

    /// Rebuild the sphere–wall candidates from the current positions: for each particle
    /// in order (none where `skip` is set), each active wall in order whose surface is
    /// nearer than `radius + skin` \[m\]. Entries that stay listed keep their tangential
    /// and (with `keep_rolling`) rolling history; new ones start at zero. The wall offsets
    /// are stored as the reference of the travel bound.
    pub fn rebuild(
        &mut self,
        pos: &[Vec3],
        radius: &[f64],
        walls: &[Wall],
        skip: &[bool],
        skin: f64,
        keep_rolling: bool,
    ) {
        let n = pos.len();
        let old = std::mem::take(self);
        let mut wl = WallList {
            start: vec![0; n + 1],
            ref_offset: walls.iter().map(|w| w.offset).collect(),
            ref_turn: walls
                .iter()
                .map(|w| {
                    w.rotation.map(|rotation| {
                        let anchor = w.anchor();
                        let reach = pos.iter().map(|x| (x - anchor).norm()).fold(0.0, f64::max);
                        TurnRef {
                            rotation,
                            anchor,
                            reach,
                        }
                    })
                })
                .collect(),
            ..Default::default()
        };
        let mut o = 0usize;
        for i in 0..n {
            if skip[i] {
                wl.start[i + 1] = wl.particle.len() as u32;
                continue;
            }
            for (w, wall) in walls.iter().enumerate() {
                let near = wall.active
                    && wall
                        .touch(&pos[i])
                        .is_some_and(|t| t.dist < radius[i] + skin);
                if !near {
                    continue;
                }
                wl.particle.push(i as u32);
                wl.wall.push(w as u16);
                while o < old.particle.len()
                    && (old.particle[o] as usize, old.wall[o] as usize) < (i, w)
                {
                    o += 1;
                }
                let keep = o < old.particle.len()
                    && old.particle[o] as usize == i
                    && old.wall[o] as usize == w;
                wl.hist_t
                    .push(if keep { old.hist_t[o] } else { Vec3::zeros() });
                if keep_rolling {
                    let h = if keep && !old.hist_r.is_empty() {
                        old.hist_r[o]
                    } else {
                        Vec3::zeros()
                    };
                    wl.hist_r.push(h);
                }
            }
            wl.start[i + 1] = wl.particle.len() as u32;
        }
        *self = wl;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::rng::Rng;

    fn cloud(n: usize, seed: u64) -> (Vec<Vec3>, Vec<f64>) {
        let mut r = Rng::new(seed);
        let pos = (0..n)
            .map(|_| Vec3::new(r.uniform(), r.uniform(), r.uniform()) * 0.02)
            .collect();
        let rad = (0..n).map(|_| r.range(0.4e-3, 0.6e-3)).collect();
        (pos, rad)
    }

    #[test]
    fn cell_grid_finds_exactly_the_brute_force_pairs() {
        let (pos, rad) = cloud(1500, 3);
        let skin = 0.2e-3;
        let (rs, pj) = pairs_cells(&pos, &rad, skin);
        let mut brute = Vec::new();
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                let c = rad[i] + rad[j] + skin;
                if (pos[i] - pos[j]).norm_squared() < c * c {
                    brute.push((i as u32, j as u32));
                }
            }
        }
        let mut got = Vec::new();
        for i in 0..pos.len() {
            for k in rs[i]..rs[i + 1] {
                got.push((i as u32, pj[k as usize]));
            }
        }
        assert!(!brute.is_empty());
        assert_eq!(got, brute);
        let (rs2, pj2) = pairs_kdtree(&pos, &rad, skin);
        assert_eq!((rs2, pj2), (rs, pj));
    }

    #[test]
    fn csr_by_key_groups_indices_by_key_in_order() {
        let mut r = Rng::new(11);
        let n = 37;
        let keys: Vec<u32> = (0..500).map(|_| (r.uniform() * n as f64) as u32).collect();
        let mut lists = vec![Vec::new(); n];
        for (k, &c) in keys.iter().enumerate() {
            lists[c as usize].push(k as u32);
        }
        let mut start = vec![0u32];
        let mut items = Vec::new();
        for l in lists {
            items.extend(l);
            start.push(items.len() as u32);
        }
        assert_eq!(csr_by_key(&keys, n), (start, items));
        assert_eq!(csr_by_key(&[], 3), (vec![0; 4], Vec::new()));
    }

    #[test]
    fn history_survives_a_rebuild() {
        let (pos, rad) = cloud(500, 5);
        let mut v = VerletList::new(0.3e-3);
        v.rebuild(&pos, &rad, false);
        for (k, h) in v.hist_t.iter_mut().enumerate() {
            *h = Vec3::new(k as f64, 0.0, 0.0);
        }
        let before: Vec<(u32, u32, f64)> = (0..pos.len())
            .flat_map(|i| {
                let v = &v;
                (v.row_start[i]..v.row_start[i + 1])
                    .map(move |k| (i as u32, v.partner[k as usize], v.hist_t[k as usize].x))
            })
            .collect();
        v.rebuild(&pos, &rad, false);
        let mut k = 0;
        for (i, j, h) in before {
            let row = v.row_start[i as usize]..v.row_start[i as usize + 1];
            let found = row
                .clone()
                .find(|&q| v.partner[q as usize] == j)
                .expect("pair kept");
            assert_eq!(v.hist_t[found as usize].x, h);
            k += 1;
        }
        assert!(k > 100);
    }
}
