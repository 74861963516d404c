//! The sleeve: a membrane lattice ([`crate::engine::membrane`]) held by particle slot in
//! the simulation, with its edge springs and dashpots, bending hinges, follower pressure
//! and clamped end rings. [`SleeveParams`] is what it is built from; the scene converts
//! its `[[membranes]]` entries into them, so the engine never reads a scene type.

use crate::engine::contact::lanes::{Lane, Lx, Packed, LANES};
use crate::engine::membrane::{self, Lattice};
use crate::engine::neighbor::csr_by_key;
use crate::engine::particles::Particles;
use crate::engine::ramp::Ramp;
use crate::engine::team::Team;
use crate::engine::walls::Wall;
use crate::engine::Vec3;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// What a sleeve is built from (SI units), besides its lattice and node slots.
#[derive(Clone, Debug)]
pub struct SleeveParams {
    /// Name (output columns).
    pub name: String,
    /// Radius of the node centres' cylinder as built \[m\].
    pub radius: f64,
    /// Sleeve thickness `t` \[m\].
    pub thickness: f64,
    /// Sleeve Young's modulus `E` \[Pa\] (edge springs `k = (√3/2) E t`).
    pub young: f64,
    /// Sleeve density [kg/m³] (node mass = density × t × the node's area).
    pub density: f64,
    /// Follower pressure \[Pa\]: > 0 presses inwards.
    pub pressure: f64,
    /// Damping ratio `ζ` of the edge dashpots `c = 2 ζ √(k m)`.
    pub damping: f64,
    /// Hold the two end rings in place.
    pub clamp_ends: bool,
    /// Edge spring law.
    pub springs: SpringLaw,
    /// How the clamped rings are held in the plane of their platen.
    pub clamp_radial: ClampRadial,
    /// Bending hinges on every inner edge.
    pub bending: bool,
}

/// How clamped rings are held in the plane of their platen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClampRadial {
    /// Held at their radius.
    #[default]
    Fixed,
    /// Free to slide radially (and around).
    Free,
}

/// Edge spring law of a membrane.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpringLaw {
    /// Force only when stretched beyond the rest length.
    #[default]
    TensionOnly,
    /// Force in tension and compression.
    Linear,
}

/// A membrane in the simulation: its lattice by particle slot, springs and pressure.
#[derive(Clone, Debug)]
pub struct Sleeve {
    /// Name (output columns).
    pub name: String,
    /// Particle slot of each lattice node.
    pub slots: Vec<u32>,
    /// Triangles (lattice node indices, outward).
    pub triangles: Vec<[u32; 3]>,
    /// Edges (lattice node indices) and their rest lengths \[m\].
    pub edges: Vec<([u32; 2], f64)>,
    /// End-ring polygons (lattice node indices), bottom then top.
    pub caps: [Vec<u32>; 2],
    /// Edge spring stiffness `k = (√3/2) E t` [N/m] ([`membrane::edge_stiffness`]).
    pub k: f64,
    /// Edge dashpot [N·s/m].
    pub c: f64,
    /// Follower pressure \[Pa\] (> 0 presses inwards).
    pub pressure: f64,
    /// Lattice nodes held in place (the bottom ring, then the top ring).
    pub clamped: Vec<u32>,
    /// Walls the bottom and top rings move with (their velocity), if any.
    pub clamp_walls: Option<[usize; 2]>,
    /// Pressure ramp of the stage \[Pa\].
    pub ramp: Ramp,
    /// Every node held in place (the sleeve lining the mould during preparation).
    pub held: bool,
    /// Edge springs carry tension only (a thin sleeve wrinkles instead of carrying
    /// in-plane compression).
    pub tension_only: bool,
    /// Contact radius of the nodes \[m\].
    pub node_radius: f64,
    /// Radius of the node centres' cylinder as built \[m\].
    pub radius: f64,
    /// The clamped rings slide radially on their platens (only the axial position is
    /// tied to the platen), instead of being held at their radius.
    pub radial_free: bool,
    /// Edges of each lattice node (CSR: offsets, then `2 × edge + side`, side 1 where the
    /// node is the edge's second end), in edge order.
    pub node_edges: (Vec<u32>, Vec<u32>),
    /// Triangles of each lattice node (CSR: offsets, triangle indices), in order.
    pub node_tris: (Vec<u32>, Vec<u32>),
    /// Signed distance of each clamped node to its platen's plane as built \[m\] (filled
    /// by `Simulation::add_membrane` when `radial_free`).
    pub ring_offset: Vec<f64>,
    /// Bending hinges (lattice nodes `[w₁, u, v, w₂]`, [`membrane::hinges`]) and
    /// their rest dihedral angles \[rad\]; empty without bending.
    pub hinges: Vec<([u32; 4], f64)>,
    /// Hinge constant `k_b` [N·m/rad²] ([`membrane::hinge_stiffness`]).
    pub kb: f64,
    /// Hinges of each lattice node (CSR: offsets, then `4 × hinge + position`), in order.
    pub node_hinges: (Vec<u32>, Vec<u32>),
}

/// One edge spring as it is now ([`Sleeve::edge`]).
#[derive(Clone, Copy, Debug)]
pub struct EdgeNow {
    /// Vector from the first node to the second \[m\].
    pub d: Vec3,
    /// Unit vector along `d`.
    pub u: Vec3,
    /// Stretch `l − l₀` \[m\].
    pub stretch: f64,
    /// Stretch rate `(v₂ − v₁) · u` [m/s].
    pub rate: f64,
    /// Spring plus dashpot force on the first node along `u` \[N\].
    pub force: f64,
}

impl Sleeve {
    /// Edge `e` at particle positions `pos` and velocities `vel`; `None` while it is
    /// slack (tension-only springs at or below their rest length).
    #[inline]
    pub fn edge(&self, e: usize, pos: &[Vec3], vel: &[Vec3]) -> Option<EdgeNow> {
        self.edge_with(e, |i| {
            let s = self.slots[i as usize] as usize;
            (pos[s], vel[s])
        })
    }

    /// Edge `e` with `node(i)` giving lattice node `i`'s position and velocity.
    #[inline(always)]
    fn edge_with(&self, e: usize, node: impl Fn(u32) -> (Vec3, Vec3)) -> Option<EdgeNow> {
        let ([a, b], rest) = self.edges[e];
        let ((xa, va), (xb, vb)) = (node(a), node(b));
        let d = xb - xa;
        let len = d.norm();
        if self.tension_only && len <= rest {
            return None;
        }
        let u = d / len;
        let rate = (vb - va).dot(&u);
        Some(EdgeNow {
            d,
            u,
            stretch: len - rest,
            rate,
            force: self.k * (len - rest) + self.c * rate,
        })
    }

    /// The bending energy `½ k_b (θ − θ₀)²` of hinge `h` and its forces on the four
    /// nodes, positions by lattice node.
    pub fn hinge(&self, h: usize, pos: impl Fn(u32) -> Vec3) -> (f64, [Vec3; 4]) {
        let (nodes, rest) = self.hinges[h];
        let (theta, g) = membrane::dihedral(nodes.map(pos));
        let d = membrane::wrap_angle(theta - rest);
        (0.5 * self.kb * d * d, g.map(|q| q * (-self.kb * d)))
    }

    /// The sleeve's forces on its nodes this step, written to `ext` by particle slot, from
    /// the particles' packed records `pk` (current at this point of the step: the pair
    /// pass has just read them). Passes on `team`: each edge's spring and dashpot force on
    /// its first node, four edges at a time ([`edge_rows`]), each hinge's forces (with
    /// bending), each triangle's follower pressure load `−p A n / 3` on each of its nodes
    /// (with a pressure); then each node sums its own in the fixed order of its incidence
    /// lists, so the result does not depend on the thread count. Returns the edge
    /// dashpots' loss and (with a pressure) the pressure's work this step \[J\]: each edge's
    /// loss is counted at its first node and each triangle's work at its first corner,
    /// summed over fixed blocks of nodes in the node pass, then over the blocks in order.
    ///
    /// Measured on the full VPP sample (8,580 nodes, 25,520 edges, 16,940 triangles, no
    /// hinges), one thread: the node pass with each triangle's load recomputed at each
    /// corner (no stored triangles) took 390 µs a step, against 270 µs for the triangle
    /// pass and the node pass here; before the energy sums went into the node pass, they
    /// and the copy into `ext` took 75 µs a step on the calling thread. One edge or
    /// triangle at a time, from the position and velocity arrays, the edge pass took
    /// 9.4 % and the triangle pass 4.0 % of a loading run's profile; four at a time in
    /// AVX registers from the 32-byte records, 6.7 % and 3.1 % (the sleeve's share of the
    /// step went from 27.6 % to 23.8 %). The edge pass is then bound by its square root
    /// and three divisions; one reciprocal would save two, but not bit for bit.
    pub(crate) fn forces(
        &self,
        pk: &[Packed],
        dt: f64,
        team: &Arc<Team>,
        scratch: &mut MembraneScratch,
        ext: &mut [Vec3],
    ) -> (f64, Option<f64>) {
        let m = self;
        let (edge_f, tri_f, hinge_f, node_f, sums) = scratch;
        // A node's position and velocity. Membrane nodes are stored after the grains in
        // lattice order (`Particles::sort_spatially`), so neighbouring nodes sit in
        // neighbouring slots.
        let node = |i: u32| {
            let (x, v, _) = pk[m.slots[i as usize] as usize].motion();
            (x, v)
        };
        // Rows `[fx, fy, fz, loss]` by edge.
        lane_pass::<false>(m, pk, dt, team, m.edges.len(), edge_f);
        if m.hinges.is_empty() {
            hinge_f.clear();
        } else {
            team.collect(
                m.hinges.len(),
                1024,
                |h| m.hinge(h, |i| node(i).0).1,
                hinge_f,
            );
        }
        let pressure = m.pressure;
        if pressure != 0.0 {
            // Rows `[fx, fy, fz, work]` by triangle.
            lane_pass::<true>(m, pk, dt, team, m.triangles.len(), tri_f);
        } else {
            tri_f.clear();
        }
        let (edge_f, tri_f, hinge_f) = (&*edge_f, &*tri_f, &*hinge_f);
        team.collect_folded(
            m.slots.len(),
            512,
            (0.0, 0.0),
            |q| {
                let mut f = Vec3::zeros();
                let mut loss = 0.0;
                let mut work = 0.0;
                let ne = &m.node_edges;
                for &e in &ne.1[ne.0[q] as usize..ne.0[q + 1] as usize] {
                    let [fx, fy, fz, l] = edge_f[(e >> 1) as usize];
                    let fe = Vec3::new(fx, fy, fz);
                    if e & 1 == 0 {
                        f += fe;
                        loss += l;
                    } else {
                        f -= fe;
                    }
                }
                if pressure != 0.0 {
                    let nt = &m.node_tris;
                    for &t in &nt.1[nt.0[q] as usize..nt.0[q + 1] as usize] {
                        let [fx, fy, fz, w] = tri_f[t as usize];
                        f += Vec3::new(fx, fy, fz);
                        if m.triangles[t as usize][0] as usize == q {
                            work += w;
                        }
                    }
                }
                let nh = &m.node_hinges;
                for &e in &nh.1[nh.0[q] as usize..nh.0[q + 1] as usize] {
                    f += hinge_f[(e >> 2) as usize][(e & 3) as usize];
                }
                (f, (loss, work))
            },
            |a, b| (a.0 + b.0, a.1 + b.1),
            node_f,
            sums,
        );
        for (q, &s) in m.slots.iter().enumerate() {
            ext[s as usize] = node_f[q];
        }
        let (damping, vacuum) = sums.iter().fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
        (damping, (pressure != 0.0).then_some(vacuum))
    }

    /// From its parameters, its lattice and the particle slots of the lattice nodes.
    pub fn new(spec: &SleeveParams, lat: &Lattice, slots: Vec<u32>) -> Sleeve {
        let k = membrane::edge_stiffness(spec.young, spec.thickness);
        let areas = lat.node_areas();
        let m_mean = spec.density * spec.thickness * areas.iter().sum::<f64>() / areas.len() as f64;
        let edges = lat
            .edges
            .iter()
            .map(|e| {
                let l = (lat.nodes[e[0] as usize] - lat.nodes[e[1] as usize]).norm();
                (*e, l)
            })
            .collect();
        let n = lat.nodes.len();
        // Incidence lists as compressed rows by node: the sort key of each edge end, triangle
        // corner or hinge node is its node, and its index in the flat list is `2 × edge +
        // side`, `3 × triangle + corner` or `4 × hinge + position`.
        let ends: Vec<u32> = lat.edges.iter().flatten().copied().collect();
        let corners: Vec<u32> = lat.triangles.iter().flatten().copied().collect();
        let ne = csr_by_key(&ends, n);
        let (tri_start, tri_corner) = csr_by_key(&corners, n);
        let nt = (tri_start, tri_corner.into_iter().map(|k| k / 3).collect());
        let hinges: Vec<([u32; 4], f64)> = if spec.bending {
            membrane::hinges(&lat.triangles)
                .into_iter()
                .map(|h| (h, membrane::dihedral(h.map(|i| lat.nodes[i as usize])).0))
                .collect()
        } else {
            Vec::new()
        };
        let nh = csr_by_key(&hinges.iter().flat_map(|(h, _)| *h).collect::<Vec<_>>(), n);
        Sleeve {
            node_hinges: nh,
            hinges,
            kb: membrane::hinge_stiffness(spec.young, spec.thickness),
            node_edges: ne,
            node_tris: nt,
            name: spec.name.clone(),
            slots,
            triangles: lat.triangles.clone(),
            edges,
            caps: lat.caps(),
            k,
            // Two nodes of mass m on a spring: reduced mass m/2.
            c: 2.0 * spec.damping * (k * 0.5 * m_mean).sqrt(),
            pressure: spec.pressure,
            clamped: if spec.clamp_ends {
                lat.end_rings()
            } else {
                Vec::new()
            },
            clamp_walls: None,
            ramp: Ramp::hold(spec.pressure),
            held: false,
            radial_free: spec.clamp_radial == ClampRadial::Free,
            ring_offset: Vec::new(),
            tension_only: spec.springs == SpringLaw::TensionOnly,
            node_radius: 0.5 * lat.side,
            radius: spec.radius,
        }
    }

    /// Lateral area of the membrane (the sum of its triangles) \[m²\].
    pub fn area(&self, pos: &[Vec3]) -> f64 {
        let slot = |i: u32| pos[self.slots[i as usize] as usize];
        self.triangles
            .iter()
            .map(|t| 0.5 * membrane::area2(slot(t[0]), slot(t[1]), slot(t[2])).norm())
            .sum()
    }

    /// Area vector of end cap `end` (0 bottom, 1 top), pointing out of the enclosed
    /// volume \[m²\].
    pub fn cap_area(&self, pos: &[Vec3], end: usize) -> Vec3 {
        self.cap(pos, end).0
    }

    /// The sealed end `end`'s outward area vector (as [`Sleeve::cap_area`]) and the mean
    /// of its ring nodes \[m\] (on a regular ring, the centroid, where the outside
    /// pressure's resultant acts on a flat cap).
    pub fn cap(&self, pos: &[Vec3], end: usize) -> (Vec3, Vec3) {
        let ring = &self.caps[end];
        let x = |k: usize| pos[self.slots[ring[k] as usize] as usize];
        let c = (0..ring.len()).map(x).sum::<Vec3>() / ring.len() as f64;
        let mut a = Vec3::zeros();
        for k in 0..ring.len() {
            a += (x(k) - c).cross(&(x((k + 1) % ring.len()) - c));
        }
        let a = 0.5 * a;
        // Orient outwards: the bottom cap faces away from the top ring and vice versa.
        let other = &self.caps[1 - end];
        let co = (0..other.len())
            .map(|k| pos[self.slots[other[k] as usize] as usize])
            .sum::<Vec3>()
            / other.len() as f64;
        if a.dot(&(c - co)) < 0.0 {
            (-a, c)
        } else {
            (a, c)
        }
    }

    /// Volume enclosed by the membrane and its two end caps \[m³\].
    pub fn volume(&self, pos: &[Vec3]) -> f64 {
        membrane::enclosed_volume(
            |i| pos[self.slots[i as usize] as usize],
            &self.triangles,
            &self.caps,
        )
    }
}

/// Work arrays of the membrane forces: rows `[fx, fy, fz, loss]` of each edge's force on
/// its first node and its dashpot loss this step, rows `[fx, fy, fz, work]` of each
/// triangle's load on each of its nodes and its pressure work (both padded to whole
/// groups of [`LANES`]), each hinge's forces on its four nodes, node totals, and each
/// block of nodes' dashpot loss and pressure work.
pub(crate) type MembraneScratch = (
    Vec<[f64; 4]>,
    Vec<[f64; 4]>,
    Vec<[Vec3; 4]>,
    Vec<Vec3>,
    Vec<(f64, f64)>,
);

/// Carry every clamped ring with the wall it rides on. Held rings (no inverse mass) get
/// the wall's velocity at the node (its spin's part included, for a wall on a turning
/// body), so the drift moves them with it; radially free rings on a plane
/// keep their in-plane motion and are put back at their distance from the plane, with
/// the plane's normal velocity; with `pk`, the nodes' packed records follow. Returns the
/// largest such correction \[m\] (it adds to the travel bound of the neighbour lists).
pub(crate) fn carry_clamped_rings<'w>(
    membranes: &[Sleeve],
    p: &mut Particles,
    mut pk: Option<&mut [Packed]>,
    wall: impl Fn(usize) -> &'w Wall,
) -> f64 {
    let mut moved = 0.0f64;
    for m in membranes {
        let Some([wa, wb]) = m.clamp_walls else {
            continue;
        };
        if m.held {
            continue;
        }
        let half = m.clamped.len() / 2;
        let radial = m.radial_free && m.ring_offset.len() == m.clamped.len();
        for (q, &c) in m.clamped.iter().enumerate() {
            let i = m.slots[c as usize] as usize;
            let w = wall(if q < half { wa } else { wb });
            let plane = w.plane();
            match plane.filter(|_| radial) {
                Some((x0, n)) => {
                    let err = (p.pos[i] - x0).dot(&n) - m.ring_offset[q];
                    p.pos[i] -= n * err;
                    moved = moved.max(err.abs());
                    let vi = p.vel[i];
                    let v = w.velocity_at(&p.pos[i]);
                    p.vel[i] = vi - n * vi.dot(&n) + n * v.dot(&n);
                }
                None => p.vel[i] = w.velocity_at(&p.pos[i]),
            }
            if let Some(pk) = pk.as_deref_mut() {
                pk[i].set_motion(&p.pos[i], &p.vel[i], &p.omega[i]);
            }
        }
    }
    moved
}

/// Edges or triangles in one block of the lane passes (a multiple of [`LANES`]).
const LANE_BLOCK: usize = 1024;

/// The edge pass (`TRI` false) or the triangle pass (`TRI` true) over its `count`
/// elements on `team`, into `rows` padded to whole groups of [`LANES`].
fn lane_pass<const TRI: bool>(
    m: &Sleeve,
    pk: &[Packed],
    dt: f64,
    team: &Arc<Team>,
    count: usize,
    rows: &mut Vec<[f64; 4]>,
) {
    rows.resize(count.div_ceil(LANES) * LANES, [0.0; 4]);
    let items: Vec<_> = rows.chunks_mut(LANE_BLOCK).collect();
    team.map(
        items,
        None,
        |b, block| lane_block::<TRI>(m, pk, dt, b * LANE_BLOCK, block),
        &mut Vec::new(),
    );
}

/// One block of the edge pass (`TRI` false: [`edge_rows`]) or of the triangle pass
/// (`TRI` true: [`tri_rows`]) from element `e0`, four at a time; the AVX2 build where the
/// CPU has it (the same numbers).
fn lane_block<const TRI: bool>(
    m: &Sleeve,
    pk: &[Packed],
    dt: f64,
    e0: usize,
    rows: &mut [[f64; 4]],
) {
    #[cfg(target_arch = "x86_64")]
    if crate::engine::contact::lanes::has_avx2() {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { lane_block_avx2::<TRI>(m, pk, dt, e0, rows) };
    }
    lane_block_impl::<TRI, Lx>(m, pk, dt, e0, rows);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn lane_block_avx2<const TRI: bool>(
    m: &Sleeve,
    pk: &[Packed],
    dt: f64,
    e0: usize,
    rows: &mut [[f64; 4]],
) {
    lane_block_impl::<TRI, crate::engine::contact::lanes::Ly>(m, pk, dt, e0, rows);
}

#[inline(always)]
fn lane_block_impl<const TRI: bool, L: Lane>(
    m: &Sleeve,
    pk: &[Packed],
    dt: f64,
    e0: usize,
    rows: &mut [[f64; 4]],
) {
    for (g, out) in rows.chunks_exact_mut(LANES).enumerate() {
        let e = e0 + g * LANES;
        out.copy_from_slice(&if TRI {
            tri_rows::<L>(m, pk, dt, e)
        } else {
            edge_rows::<L>(m, pk, dt, e)
        });
    }
}

/// Edges `e0 .. e0 + LANES` at once (past the last edge, the last edge again): each one's
/// spring and dashpot force on its first node and its dashpot loss `c ṡ² Δt` this step,
/// as rows `[fx, fy, fz, loss]`, zero for a slack tension-only edge. The operations are
/// those of [`Sleeve::edge_with`] in the same order, so each row is bitwise the edge's
/// scalar result (the test below).
#[inline(always)]
fn edge_rows<L: Lane>(m: &Sleeve, pk: &[Packed], dt: f64, e0: usize) -> [[f64; 4]; LANES] {
    let last = m.edges.len() - 1;
    let edge = each([0, 1, 2, 3], |l| &m.edges[(e0 + l).min(last)]);
    let rec = |end: usize| each(edge, |e| &pk[m.slots[e.0[end] as usize] as usize]);
    let (a, b) = (rec(0), rec(1));
    let [xa, ya, za, _] = L::columns4(each(a, |r| &r.xr));
    let [xb, yb, zb, _] = L::columns4(each(b, |r| &r.xr));
    let [vxa, vya, vza, _] = L::columns4(each(a, |r| &r.vm));
    let [vxb, vyb, vzb, _] = L::columns4(each(b, |r| &r.vm));
    let rest = L::load(&each(edge, |e| e.1));
    let (dx, dy, dz) = (xb - xa, yb - ya, zb - za);
    let len = (dx * dx + dy * dy + dz * dz).sqrt();
    let (ux, uy, uz) = (dx / len, dy / len, dz / len);
    let rate = (vxb - vxa) * ux + (vyb - vya) * uy + (vzb - vza) * uz;
    let (k, c) = (L::splat(m.k), L::splat(m.c));
    let force = k * (len - rest) + c * rate;
    let loss = c * rate * rate * L::splat(dt);
    let rows = L::rows4(ux * force, uy * force, uz * force, loss);
    if !m.tension_only {
        return rows;
    }
    // Slack (at or below the rest length, as `len <= rest`: a NaN length stays taut and
    // its NaN force reaches the guards): no force, no loss.
    let slack = L::bits(len.lt(rest)) | L::bits(len.eq(rest));
    let mut rows = rows;
    for (l, r) in rows.iter_mut().enumerate() {
        if slack >> l & 1 == 1 {
            *r = [0.0; 4];
        }
    }
    rows
}

/// Triangles `t0 .. t0 + LANES` at once (past the last, the last again): each one's
/// follower pressure load `−p A n / 3` on each of its corners and the pressure's work
/// this step `f · (v_a + v_b + v_c) Δt`, as rows `[fx, fy, fz, work]`. The operations
/// are those of [`membrane::area2`] and the scalar load in the same order, so each row
/// is bitwise the triangle's scalar result (the test below).
#[inline(always)]
fn tri_rows<L: Lane>(m: &Sleeve, pk: &[Packed], dt: f64, t0: usize) -> [[f64; 4]; LANES] {
    let last = m.triangles.len() - 1;
    let tri = each([0, 1, 2, 3], |l| &m.triangles[(t0 + l).min(last)]);
    let rec = |c: usize| each(tri, |t| &pk[m.slots[t[c] as usize] as usize]);
    let (a, b, c) = (rec(0), rec(1), rec(2));
    let [xa, ya, za, _] = L::columns4(each(a, |r| &r.xr));
    let [xb, yb, zb, _] = L::columns4(each(b, |r| &r.xr));
    let [xc, yc, zc, _] = L::columns4(each(c, |r| &r.xr));
    let [vxa, vya, vza, _] = L::columns4(each(a, |r| &r.vm));
    let [vxb, vyb, vzb, _] = L::columns4(each(b, |r| &r.vm));
    let [vxc, vyc, vzc, _] = L::columns4(each(c, |r| &r.vm));
    // (b − a) × (c − a), as nalgebra's cross product.
    let (px, py, pz) = (xb - xa, yb - ya, zb - za);
    let (qx, qy, qz) = (xc - xa, yc - ya, zc - za);
    let s = L::splat(-m.pressure / 6.0);
    let fx = (py * qz - pz * qy) * s;
    let fy = (pz * qx - px * qz) * s;
    let fz = (px * qy - py * qx) * s;
    let (sx, sy, sz) = (vxa + vxb + vxc, vya + vyb + vyc, vza + vzb + vzc);
    let work = (fx * sx + fy * sy + fz * sz) * L::splat(dt);
    L::rows4(fx, fy, fz, work)
}

/// `a.map(f)` for the four lanes, written out: `array::map` is not inlined into the AVX2
/// build and its call cost a quarter of the edge pass.
#[inline(always)]
fn each<T, U>(a: [T; LANES], f: impl Fn(T) -> U) -> [U; LANES] {
    let [a0, a1, a2, a3] = a;
    [f(a0), f(a1), f(a2), f(a3)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::rng::Rng;

    /// A small sleeve on a perturbed lattice (about half its edges stretched, half slack)
    /// with random node velocities, and its records, for the lane passes.
    fn jiggled(springs: SpringLaw) -> (Sleeve, Vec<Packed>) {
        let lat = Lattice::cylinder(Vec3::zeros(), 0.01, 0.02, 0.002);
        let spec = SleeveParams {
            name: "s".into(),
            radius: 0.01,
            thickness: 1.5e-4,
            young: 1.0e7,
            density: 950.0,
            pressure: 5.0e4,
            damping: 0.1,
            clamp_ends: false,
            springs,
            clamp_radial: ClampRadial::Fixed,
            bending: false,
        };
        // Slots in reverse, so the lanes read records through the slot indirection.
        let n = lat.nodes.len();
        let slots: Vec<u32> = (0..n as u32).rev().collect();
        let m = Sleeve::new(&spec, &lat, slots);
        let mut rng = Rng::new(7);
        let mut u = || rng.uniform() - 0.5;
        let mut pk = vec![Packed::default(); n];
        for (i, x) in lat.nodes.iter().enumerate() {
            let x = x + Vec3::new(u(), u(), u()) * 4.0e-4;
            let v = Vec3::new(u(), u(), u());
            pk[m.slots[i] as usize] = Packed::new(&x, 5.0e-4, &v, 1.0e-6, &Vec3::zeros());
        }
        (m, pk)
    }

    /// The scalar edge pass of before, one edge at a time through [`Sleeve::edge_with`].
    fn edge_scalar(m: &Sleeve, pk: &[Packed], dt: f64, e: usize) -> [f64; 4] {
        let node = |i: u32| {
            let (x, v, _) = pk[m.slots[i as usize] as usize].motion();
            (x, v)
        };
        match m.edge_with(e, node) {
            Some(s) => {
                let f = s.u * s.force;
                [f.x, f.y, f.z, m.c * s.rate * s.rate * dt]
            }
            None => [0.0; 4],
        }
    }

    /// The scalar triangle load of before.
    fn tri_scalar(m: &Sleeve, pk: &[Packed], dt: f64, t: usize) -> [f64; 4] {
        let [a, b, c] = m.triangles[t].map(|i| pk[m.slots[i as usize] as usize].motion());
        let f = membrane::area2(a.0, b.0, c.0) * (-m.pressure / 6.0);
        [f.x, f.y, f.z, f.dot(&(a.1 + b.1 + c.1)) * dt]
    }

    /// Every lane of the edge and triangle passes, on both builds, is bitwise the scalar
    /// result, slack edges included (and the padded lanes past the end repeat the last).
    #[test]
    fn lane_passes_equal_the_scalar_ones() {
        let dt = 1.0e-6;
        for springs in [SpringLaw::TensionOnly, SpringLaw::Linear] {
            let (m, pk) = jiggled(springs);
            let slack = (0..m.edges.len())
                .filter(|&e| edge_scalar(&m, &pk, dt, e) == [0.0; 4])
                .count();
            if springs == SpringLaw::TensionOnly {
                assert!(
                    slack > m.edges.len() / 5 && slack < m.edges.len() * 4 / 5,
                    "{slack} of {} edges slack: the test needs both kinds",
                    m.edges.len()
                );
            } else {
                assert_eq!(slack, 0);
            }
            let ne = m.edges.len().div_ceil(LANES) * LANES;
            let nt = m.triangles.len().div_ceil(LANES) * LANES;
            let mut portable = (vec![[0.0; 4]; ne], vec![[0.0; 4]; nt]);
            lane_block_impl::<false, Lx>(&m, &pk, dt, 0, &mut portable.0);
            lane_block_impl::<true, Lx>(&m, &pk, dt, 0, &mut portable.1);
            let mut dispatched = (vec![[0.0; 4]; ne], vec![[0.0; 4]; nt]);
            lane_block::<false>(&m, &pk, dt, 0, &mut dispatched.0);
            lane_block::<true>(&m, &pk, dt, 0, &mut dispatched.1);
            let builds = [
                ("portable", portable),
                ("dispatched (AVX2 where the CPU has it)", dispatched),
            ];
            // Each row against the scalar result of its element (the padded lanes past
            // the end repeat the last element).
            let same =
                |name: &str, what: &str, rows: &[[f64; 4]], want: &dyn Fn(usize) -> [f64; 4]| {
                    for (k, row) in rows.iter().enumerate() {
                        let w = want(k);
                        assert_eq!(
                            row.map(f64::to_bits),
                            w.map(f64::to_bits),
                            "{name}: {what} {k}"
                        );
                    }
                };
            for (name, (er, tr)) in &builds {
                let last_e = m.edges.len() - 1;
                same(name, "edge", er, &|e| {
                    edge_scalar(&m, &pk, dt, e.min(last_e))
                });
                let last_t = m.triangles.len() - 1;
                same(name, "triangle", tr, &|t| {
                    tri_scalar(&m, &pk, dt, t.min(last_t))
                });
            }
        }
    }
}
