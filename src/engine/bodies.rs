//! Rigid bodies and joints (rapier3d, the `f64` build): plates, bars and loading elements
//! that carry walls and move under what the sample pushes on those walls.
//!
//! The coupling enters the step in one place (docs: `engine/simulation/mod.rs`, step 0):
//! before a step, each body takes the load of the stored forces on the walls it carries
//! (grain and sleeve contacts, the clamped rings, the vacuum on the sealed ends), summed in
//! a fixed order, and rapier advances every body one DEM step with its joints; step 2 then
//! places those walls at the new poses. Rapier runs serially on one thread, so the result
//! does not depend on the thread count, and its whole world is kept in checkpoints (bincode
//! of rapier's own serde forms), so a resumed run continues bit for bit.
//!
//! Rapier integrates a body by symplectic Euler (`v += Δt F/m`, then `x += Δt v`), which
//! with its velocity read at the half step is the leapfrog form of the grains' velocity
//! Verlet: both take the force of the same evaluation, so momentum passes between grains
//! and bodies exactly (the test of a sphere striking a free plate checks this).
//!
//! Springs are rapier's own: a joint's free axes can carry a force-based motor with a
//! stiffness and a damping (a torsion spring about a spherical joint, a linear one along a
//! prismatic joint), and a spring joint links two anchor points with a rest length.
//! Pushers are this module's own: a one-sided penalty force between a face on one body
//! and a point on another, computed before rapier's step and added to both bodies' loads
//! (rapier's contacts would need colliders and its own contact model).
//!
//! Rapier's two habits that cost a test each here: it keeps applied forces and torques
//! until they are reset, forces and torques apart (`reset_forces` leaves the torque), and
//! it keeps a joint's impulse of the last of its substeps, as the push on the first body.

use crate::engine::walls::Motion;
use crate::engine::Vec3;
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rapier3d_f64::prelude::*;
use serde::{Deserialize, Serialize};

/// A rigid body as built: its mass properties and where it starts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BodySpec {
    /// Name used in the scene and in outputs.
    pub name: String,
    /// Mass \[kg\].
    pub mass: f64,
    /// Principal moments of inertia about the centre of mass, along the world axes at
    /// the start \[kg·m²\].
    pub inertia: Vec3,
    /// Centre of mass at the start \[m\].
    pub centre: Vec3,
    /// How the body moves.
    pub drive: Drive,
}

/// How a body moves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Drive {
    /// Under its loads, gravity and joints.
    Free,
    /// Held where it is (a base bolted to the test stand).
    Fixed,
    /// On a prescribed translation of its centre, `Motion::Program` or `Motion::Velocity`
    /// relative to the start (an actuator's loading element); it pushes on what it is
    /// jointed or sprung to whatever that costs.
    Driven(Motion),
}

/// What a joint leaves free, with an optional spring on the free axes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum JointKind {
    /// No relative motion.
    Fixed,
    /// A ball joint: the anchor points coincide, every rotation is free.
    Spherical,
    /// A hinge about `axis` (world, at the start).
    Revolute {
        /// Hinge axis (unit).
        axis: Vec3,
    },
    /// A slider along `axis` (world, at the start), no rotation.
    Prismatic {
        /// Slide axis (unit).
        axis: Vec3,
    },
    /// A spring between the two anchor points (no other constraint), rest length
    /// `rest` \[m\].
    Spring {
        /// Rest length \[m\].
        rest: f64,
    },
}

/// A spring on a joint's free axes: force `−k x − c ẋ` (or torque `−k θ − c θ̇`) from
/// the joint's starting configuration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointSpring {
    /// Stiffness \[N/m\] or \[N·m/rad\].
    pub stiffness: f64,
    /// Damping \[N·s/m\] or \[N·m·s/rad\].
    pub damping: f64,
}

/// A joint between two bodies, at a world point at the start.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointSpec {
    /// Name used in the scene and in outputs.
    pub name: String,
    /// First body (index into the body list).
    pub a: usize,
    /// Second body.
    pub b: usize,
    /// What it leaves free.
    pub kind: JointKind,
    /// Anchor on body `a` at the start \[m\] (world).
    pub anchor_a: Vec3,
    /// Anchor on body `b` at the start \[m\] (world); the same point as `anchor_a` for
    /// all kinds but `Spring`.
    pub anchor_b: Vec3,
    /// Spring on the free axes, if any (required for `Spring`).
    pub spring: Option<JointSpring>,
}

/// A one-sided penalty contact: a flat face on body `a` (an actuator's loading element)
/// pushes on a point of body `b` with `f = k·δ + c·δ̇` along the face's normal while the
/// point is behind the face (`δ > 0`, and never pulling), as the paper's FE model had a
/// penalty contact between the loading element and the absorber.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PusherSpec {
    /// Name used in the scene and in outputs.
    pub name: String,
    /// The body with the face.
    pub a: usize,
    /// The body pushed.
    pub b: usize,
    /// A point of the face at the start \[m\] (world).
    pub face: Vec3,
    /// The face's unit normal at the start, towards body `b`.
    pub normal: Vec3,
    /// The point of body `b` that the face pushes, at the start \[m\] (world).
    pub point: Vec3,
    /// Penalty stiffness \[N/m\].
    pub stiffness: f64,
    /// Penalty damping \[N·s/m\].
    pub damping: f64,
}

impl PusherSpec {
    /// The contact with its bodies where the frames `fa` (of `a`) and `fb` (of `b`) put
    /// them: the face's normal, the pushed point \[m\] and its penetration behind the face
    /// \[m\] (negative while apart).
    fn contact(&self, fa: &Frame, fb: &Frame) -> (Vec3, Vec3, f64) {
        let n = fa.rotation * self.normal;
        let face = fa.rotation * self.face + fa.translation;
        let q = fb.rotation * self.point + fb.translation;
        (n, q, (face - q).dot(&n))
    }
}

/// The load on one body for one step: force \[N\] and torque about its centre of mass
/// \[N·m\].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Load {
    /// Force \[N\].
    pub force: Vec3,
    /// Torque about the centre of mass \[N·m\].
    pub torque: Vec3,
}

/// Where a body is now, relative to where it was built.
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    /// Rotation since the start.
    pub rotation: UnitQuaternion<f64>,
    /// Translation such that a point `x₀` of the body at the start is now at
    /// `rotation · x₀ + translation` \[m\].
    pub translation: Vec3,
    /// Centre of mass now \[m\].
    pub centre: Vec3,
    /// Velocity of the centre of mass \[m/s\].
    pub velocity: Vec3,
    /// Angular velocity \[rad/s\].
    pub spin: Vec3,
}

impl Frame {
    /// Velocity of the body's material point now at `x` \[m/s\].
    pub fn velocity_at(&self, x: &Vec3) -> Vec3 {
        self.velocity + self.spin.cross(&(x - self.centre))
    }
}

/// Rapier's world, as a checkpoint keeps it.
#[derive(Serialize, Deserialize)]
struct World {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    joints: ImpulseJointSet,
    multibody: MultibodyJointSet,
    islands: IslandManager,
    broad: DefaultBroadPhase,
    narrow: NarrowPhase,
    ccd: CCDSolver,
    params: IntegrationParameters,
    /// Drive of each body in the current stage (a stage may hold or release a body).
    drives: Vec<Drive>,
    /// Each driven body's centre when its drive began \[m\].
    drive_origin: Vec<Vec3>,
    /// Time since the current stage began \[s\].
    time: f64,
    /// Each pusher's force on its body `b` at the last step \[N\] (≥ 0) and its
    /// penetration then \[m\] (negative: apart).
    pushes: Vec<(f64, f64)>,
    /// The bodies' energy flows since the start ([`Flows`]).
    flows: Flows,
}

/// The rigid bodies' energy flows since the start \[J\], summed each step as the force
/// of the step times the displacement it makes (rapier's new velocities times the step).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Flows {
    /// Work of the driven bodies through the pushers (the actuator's work on the device
    /// and the penalty contact).
    pub actuator: f64,
    /// Work taken up by the pushers' penalty contacts (stored in their springs while in
    /// contact, the rest lost to their dashpots): the force times the closing speed.
    pub pusher: f64,
    /// Lost to the joints' spring dampers: `c ω²` (angular axes) or `c v²` (linear).
    pub joint_damping: f64,
}

/// The energy the rigid bodies hold now \[J\].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stored {
    /// Kinetic energy of the free bodies (a driven body's motion is the actuator's).
    pub kinetic: f64,
    /// The joints' springs: `½ k θ²` on the angular axes (θ the relative rotation's
    /// angle), `½ k x²` on a slider, `½ k (l − l₀)²` for a spring joint.
    pub springs: f64,
    /// The pushers' penalty springs, `½ k δ²` while in contact.
    pub pushers: f64,
}

/// The rigid bodies of a simulation, their joints and rapier's world.
pub struct Bodies {
    /// What each body was built from (index = body id).
    pub specs: Vec<BodySpec>,
    /// What each joint was built from.
    pub joint_specs: Vec<JointSpec>,
    /// The one-sided penalty contacts between bodies.
    pub pushers: Vec<PusherSpec>,
    world: World,
    pipeline: PhysicsPipeline,
    handles: Vec<RigidBodyHandle>,
    joint_handles: Vec<ImpulseJointHandle>,
    /// Pose of each body at the start.
    start: Vec<Isometry3<f64>>,
    /// Gravity on the bodies \[m/s²\].
    gravity: Vec3,
    /// The loads of a step with the pushers' added (kept to spare the allocation).
    scratch: Vec<Load>,
}

impl std::fmt::Debug for Bodies {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Bodies({} bodies, {} joints)",
            self.specs.len(),
            self.joint_specs.len()
        )
    }
}

fn point(v: &Vec3) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

fn body_type(d: &Drive) -> RigidBodyType {
    match d {
        Drive::Free => RigidBodyType::Dynamic,
        Drive::Fixed => RigidBodyType::Fixed,
        Drive::Driven(_) => RigidBodyType::KinematicPositionBased,
    }
}

impl Bodies {
    /// Build the bodies and joints; `dt` is the DEM step \[s\], `gravity` acts on the free
    /// bodies \[m/s²\]. Errors name the body or joint.
    pub fn new(
        specs: Vec<BodySpec>,
        joint_specs: Vec<JointSpec>,
        dt: f64,
        gravity: Vec3,
    ) -> Result<Bodies, String> {
        Bodies::with_pushers(specs, joint_specs, Vec::new(), dt, gravity)
    }

    /// [`Bodies::new`] with one-sided penalty contacts between the bodies.
    pub fn with_pushers(
        specs: Vec<BodySpec>,
        joint_specs: Vec<JointSpec>,
        pushers: Vec<PusherSpec>,
        dt: f64,
        gravity: Vec3,
    ) -> Result<Bodies, String> {
        for p in &pushers {
            let n = specs.len();
            if p.a >= n || p.b >= n || p.a == p.b {
                return Err(format!(
                    "pusher \"{}\": bodies {} and {} must be two different bodies of {n}",
                    p.name, p.a, p.b
                ));
            }
            let ok = p.stiffness > 0.0 && p.stiffness.is_finite() && p.damping >= 0.0;
            if !ok {
                return Err(format!(
                    "pusher \"{}\": stiffness must be > 0 and damping ≥ 0",
                    p.name
                ));
            }
        }
        let mut bodies = RigidBodySet::new();
        let mut handles = Vec::new();
        let mut start = Vec::new();
        for s in &specs {
            if !(s.mass > 0.0 && s.mass.is_finite()) {
                return Err(format!("body \"{}\": mass {} must be > 0", s.name, s.mass));
            }
            if s.inertia.iter().any(|&i| !(i > 0.0 && i.is_finite())) {
                return Err(format!(
                    "body \"{}\": every principal inertia must be > 0, got {:?}",
                    s.name,
                    s.inertia.as_slice()
                ));
            }
            let pose = Isometry3::translation(s.centre.x, s.centre.y, s.centre.z);
            // The mass sits at the body's origin (its centre of mass); no collider adds
            // any. A body never sleeps: a sleeping body would skip its loads.
            let rb = RigidBodyBuilder::new(body_type(&s.drive))
                .position(pose)
                .additional_mass_properties(MassProperties::new(
                    Point3::origin(),
                    s.mass,
                    s.inertia,
                ))
                .can_sleep(false)
                .build();
            handles.push(bodies.insert(rb));
            start.push(pose);
        }
        let mut joints = ImpulseJointSet::new();
        let mut joint_handles = Vec::new();
        for j in &joint_specs {
            let n = specs.len();
            if j.a >= n || j.b >= n || j.a == j.b {
                return Err(format!(
                    "joint \"{}\": bodies {} and {} must be two different bodies of {n}",
                    j.name, j.a, j.b
                ));
            }
            let la = start[j.a].inverse_transform_point(&point(&j.anchor_a));
            let lb = start[j.b].inverse_transform_point(&point(&j.anchor_b));
            let sp = j.spring;
            let motor = |g: &mut GenericJoint, axes: &[JointAxis]| {
                if let Some(s) = sp {
                    for &ax in axes {
                        g.set_motor_model(ax, MotorModel::ForceBased);
                        g.set_motor_position(ax, 0.0, s.stiffness, s.damping);
                    }
                }
            };
            let joint: GenericJoint = match &j.kind {
                JointKind::Fixed => FixedJointBuilder::new()
                    .local_anchor1(la)
                    .local_anchor2(lb)
                    .build()
                    .into(),
                JointKind::Spherical => {
                    let mut g: GenericJoint = SphericalJointBuilder::new()
                        .local_anchor1(la)
                        .local_anchor2(lb)
                        .build()
                        .into();
                    motor(&mut g, &[JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ]);
                    g
                }
                JointKind::Revolute { axis } => {
                    let ax = UnitVector::try_new(*axis, 1e-12)
                        .ok_or(format!("joint \"{}\": the axis is zero", j.name))?;
                    let mut g: GenericJoint = RevoluteJointBuilder::new(ax)
                        .local_anchor1(la)
                        .local_anchor2(lb)
                        .build()
                        .into();
                    motor(&mut g, &[JointAxis::AngX]);
                    g
                }
                JointKind::Prismatic { axis } => {
                    let ax = UnitVector::try_new(*axis, 1e-12)
                        .ok_or(format!("joint \"{}\": the axis is zero", j.name))?;
                    let mut g: GenericJoint = PrismaticJointBuilder::new(ax)
                        .local_anchor1(la)
                        .local_anchor2(lb)
                        .build()
                        .into();
                    motor(&mut g, &[JointAxis::LinX]);
                    g
                }
                JointKind::Spring { rest } => {
                    let s = sp.ok_or(format!(
                        "joint \"{}\": a spring joint needs a stiffness",
                        j.name
                    ))?;
                    SpringJointBuilder::new(*rest, s.stiffness, s.damping)
                        .local_anchor1(la)
                        .local_anchor2(lb)
                        .spring_model(MotorModel::ForceBased)
                        .build()
                        .into()
                }
            };
            joint_handles.push(joints.insert(handles[j.a], handles[j.b], joint, true));
        }
        let params = IntegrationParameters {
            dt,
            ..IntegrationParameters::default()
        };
        let drives: Vec<Drive> = specs.iter().map(|s| s.drive.clone()).collect();
        let drive_origin = specs.iter().map(|s| s.centre).collect();
        let pushes = vec![(0.0, f64::NEG_INFINITY); pushers.len()];
        Ok(Bodies {
            specs,
            joint_specs,
            pushers,
            world: World {
                bodies,
                colliders: ColliderSet::new(),
                joints,
                multibody: MultibodyJointSet::new(),
                islands: IslandManager::new(),
                broad: DefaultBroadPhase::new(),
                narrow: NarrowPhase::new(),
                ccd: CCDSolver::new(),
                params,
                drives,
                drive_origin,
                time: 0.0,
                pushes,
                flows: Flows::default(),
            },
            pipeline: PhysicsPipeline::new(),
            handles,
            joint_handles,
            start,
            gravity,
            scratch: Vec::new(),
        })
    }

    /// Number of bodies.
    pub fn len(&self) -> usize {
        self.specs.len()
    }

    /// Whether there is no body.
    pub fn is_empty(&self) -> bool {
        self.specs.is_empty()
    }

    /// Set the drive of every body for the stage just begun; driven bodies start their
    /// path from where they are. `None` (or no entry) keeps a free or a fixed body's
    /// drive, and stops a driven one where it is (held, as a wall without a motion in a
    /// stage stays put) rather than running its path again.
    pub fn begin_stage(&mut self, drives: &[Option<Drive>]) {
        let w = &mut self.world;
        for b in 0..self.handles.len() {
            match drives.get(b) {
                Some(Some(d)) => w.drives[b] = d.clone(),
                _ if matches!(w.drives[b], Drive::Driven(_)) => w.drives[b] = Drive::Fixed,
                _ => {}
            }
            let rb = &mut w.bodies[self.handles[b]];
            let t = body_type(&w.drives[b]);
            if rb.body_type() != t {
                rb.set_body_type(t, true);
            }
            if t != RigidBodyType::Dynamic {
                rb.set_linvel(Vector3::zeros(), true);
                rb.set_angvel(Vector3::zeros(), true);
            }
            w.drive_origin[b] = *rb.translation();
        }
        w.time = 0.0;
    }

    /// Advance every body by one DEM step under `loads` (one per body; fixed and driven
    /// bodies ignore theirs), gravity and the joints.
    pub fn advance(&mut self, loads: &[Load]) {
        assert_eq!(loads.len(), self.handles.len());
        // The loads plus the pushers', in a buffer kept between steps.
        let mut all = std::mem::take(&mut self.scratch);
        all.clear();
        all.extend_from_slice(loads);
        self.add_pushes(&mut all);
        let loads = &all;
        let w = &mut self.world;
        let dt = w.params.dt;
        let tau = w.time + dt;
        for (b, load) in loads.iter().enumerate() {
            let rb = &mut w.bodies[self.handles[b]];
            // Rapier keeps applied loads until reset, forces and torques apart (a torque
            // left in place spun the plate up in the off-centre strike test).
            rb.reset_forces(false);
            rb.reset_torques(false);
            match &w.drives[b] {
                Drive::Free => {
                    rb.add_force(load.force, false);
                    rb.add_torque(load.torque, false);
                }
                Drive::Fixed => {}
                Drive::Driven(m) => {
                    let (d, _) = m.at(tau);
                    rb.set_next_kinematic_translation(w.drive_origin[b] + d);
                }
            }
        }
        self.pipeline.step(
            &self.gravity,
            &w.params,
            &mut w.islands,
            &mut w.broad,
            &mut w.narrow,
            &mut w.bodies,
            &mut w.colliders,
            &mut w.joints,
            &mut w.multibody,
            &mut w.ccd,
            None,
            &(),
            &(),
        );
        w.time = tau;
        self.scratch = all;
        self.add_flows(dt);
    }

    /// One step's energy flows after rapier's step: each pusher's force (of the step)
    /// times the new velocities at its point, each joint damper's loss at the new relative
    /// velocity.
    fn add_flows(&mut self, dt: f64) {
        let mut flows = self.world.flows;
        for (k, p) in self.pushers.iter().enumerate() {
            let (f, _) = self.world.pushes[k];
            if f == 0.0 {
                continue;
            }
            let (fa, fb) = (self.frame(p.a), self.frame(p.b));
            let (n, q, _) = p.contact(&fa, &fb);
            let (va, vb) = (fa.velocity_at(&q).dot(&n), fb.velocity_at(&q).dot(&n));
            if matches!(self.world.drives[p.a], Drive::Driven(_)) {
                flows.actuator += f * va * dt;
            }
            if matches!(self.world.drives[p.b], Drive::Driven(_)) {
                flows.actuator -= f * vb * dt;
            }
            flows.pusher += f * (va - vb) * dt;
        }
        for j in &self.joint_specs {
            let Some(sp) = j.spring else { continue };
            let (fa, fb) = (self.frame(j.a), self.frame(j.b));
            let x = fb.rotation * j.anchor_b + fb.translation;
            let rel_v = fb.velocity_at(&x) - fa.velocity_at(&x);
            let rate2 = match &j.kind {
                JointKind::Fixed => 0.0,
                JointKind::Spherical => (fb.spin - fa.spin).norm_squared(),
                JointKind::Revolute { axis } => (fb.spin - fa.spin)
                    .dot(&(fa.rotation * axis.normalize()))
                    .powi(2),
                JointKind::Prismatic { axis } => {
                    rel_v.dot(&(fa.rotation * axis.normalize())).powi(2)
                }
                JointKind::Spring { .. } => {
                    let xa = fa.rotation * j.anchor_a + fa.translation;
                    let e = (x - xa).try_normalize(1e-15).unwrap_or_else(Vec3::zeros);
                    rel_v.dot(&e).powi(2)
                }
            };
            flows.joint_damping += sp.damping * rate2 * dt;
        }
        self.world.flows = flows;
    }

    /// The bodies' energy flows since the start.
    pub fn flows(&self) -> Flows {
        self.world.flows
    }

    /// The energy the bodies, their joints' springs and the pushers hold now.
    pub fn stored(&self) -> Stored {
        let kinetic = (0..self.handles.len())
            .filter(|&b| matches!(self.world.drives[b], Drive::Free))
            .map(|b| self.world.bodies[self.handles[b]].kinetic_energy())
            .sum();
        let mut springs = 0.0;
        for j in &self.joint_specs {
            let Some(sp) = j.spring else { continue };
            let (fa, fb) = (self.frame(j.a), self.frame(j.b));
            let xa = fa.rotation * j.anchor_a + fa.translation;
            let xb = fb.rotation * j.anchor_b + fb.translation;
            let x2 = match &j.kind {
                JointKind::Fixed => 0.0,
                JointKind::Spherical | JointKind::Revolute { .. } => {
                    (fa.rotation.inverse() * fb.rotation).angle().powi(2)
                }
                JointKind::Prismatic { axis } => {
                    (xb - xa).dot(&(fa.rotation * axis.normalize())).powi(2)
                }
                JointKind::Spring { rest } => ((xb - xa).norm() - rest).powi(2),
            };
            springs += 0.5 * sp.stiffness * x2;
        }
        // The penetration now (the stored pushes are those of the step's start).
        let pushers = self
            .pushers
            .iter()
            .map(|p| {
                let depth = p.contact(&self.frame(p.a), &self.frame(p.b)).2;
                0.5 * p.stiffness * depth.max(0.0).powi(2)
            })
            .sum();
        Stored {
            kinetic,
            springs,
            pushers,
        }
    }

    /// Each pusher's force on the bodies it joins, added to `loads`; the force is kept
    /// for [`Bodies::push`].
    fn add_pushes(&mut self, loads: &mut [Load]) {
        for (k, p) in self.pushers.iter().enumerate() {
            let (fa, fb) = (self.frame(p.a), self.frame(p.b));
            let (n, q, depth) = p.contact(&fa, &fb);
            let mut f = 0.0;
            if depth > 0.0 {
                let closing = (fa.velocity_at(&q) - fb.velocity_at(&q)).dot(&n);
                f = (p.stiffness * depth + p.damping * closing).max(0.0);
            }
            let force = n * f;
            loads[p.b].force += force;
            loads[p.b].torque += (q - fb.centre).cross(&force);
            loads[p.a].force -= force;
            loads[p.a].torque -= (q - fa.centre).cross(&force);
            self.world.pushes[k] = (f, depth);
        }
    }

    /// Pusher `k`'s force on its pushed body at the last step \[N\] and the penetration
    /// then \[m\] (negative while apart).
    pub fn push(&self, k: usize) -> (f64, f64) {
        self.world.pushes[k]
    }

    /// Where body `b` is now relative to its start.
    pub fn frame(&self, b: usize) -> Frame {
        let rb = &self.world.bodies[self.handles[b]];
        let now = rb.position();
        let rel = now * self.start[b].inverse();
        Frame {
            rotation: rel.rotation,
            translation: rel.translation.vector,
            // The mass sits at the body's origin; rapier updates `center_of_mass` for
            // dynamic bodies only, the pose for all.
            centre: now.translation.vector,
            velocity: *rb.linvel(),
            spin: *rb.angvel(),
        }
    }

    /// Set the velocity of the centre of mass \[m/s\] and the angular velocity \[rad/s\]
    /// of body `b` (an initial condition).
    pub fn set_velocity(&mut self, b: usize, velocity: Vec3, spin: Vec3) {
        let rb = &mut self.world.bodies[self.handles[b]];
        rb.set_linvel(velocity, true);
        rb.set_angvel(spin, true);
    }

    /// Linear momentum \[kg·m/s\] and angular momentum about the world origin
    /// \[kg·m²/s\] of body `b`.
    pub fn momentum(&self, b: usize) -> (Vec3, Vec3) {
        let f = self.frame(b);
        let s = &self.specs[b];
        let r = f.rotation.to_rotation_matrix();
        let inertia =
            r.matrix() * nalgebra::Matrix3::from_diagonal(&s.inertia) * r.matrix().transpose();
        let p = f.velocity * s.mass;
        (p, inertia * f.spin + f.centre.cross(&p))
    }

    /// Distance between joint `j`'s two anchor points now \[m\] (0 for a joint that
    /// holds; the stretched length for a spring joint).
    pub fn joint_gap(&self, j: usize) -> f64 {
        let js = &self.joint_specs[j];
        let at = |b: usize, x: &Vec3| {
            let f = self.frame(b);
            f.rotation * x + f.translation
        };
        (at(js.a, &js.anchor_a) - at(js.b, &js.anchor_b)).norm()
    }

    /// Tilt of body `b` from its start: the angle of its rotation \[rad\].
    pub fn tilt(&self, b: usize) -> f64 {
        self.frame(b).rotation.angle()
    }

    /// Kinetic energy of the free bodies \[J\].
    pub fn kinetic_energy(&self) -> f64 {
        self.handles
            .iter()
            .map(|&h| self.world.bodies[h].kinetic_energy())
            .sum()
    }

    /// Force the joint `j` exerted on its second body over the last step \[N\] (its
    /// constraint's impulse over the time it acted; a motor spring's force is not in it).
    /// Rapier keeps the impulse of the last of its `num_solver_iterations` substeps, in
    /// the joint's frame on the first body and as the push on the first body: the force
    /// on the second is minus it over the substep (`tests/bodies.rs` checks it against a
    /// hanging bob's weight).
    pub fn joint_force(&self, j: usize) -> Vec3 {
        let jt = self
            .world
            .joints
            .get(self.joint_handles[j])
            .expect("a built joint");
        let imp = jt.impulses;
        let rb = &self.world.bodies[jt.body1];
        let frame = rb.position() * jt.data.local_frame1;
        let p = &self.world.params;
        let substep = p.dt / p.num_solver_iterations.get() as f64;
        -(frame.rotation * Vector3::new(imp[0], imp[1], imp[2])) / substep
    }

    /// Rapier's world as bytes for a checkpoint.
    pub fn save(&self) -> Vec<u8> {
        bincode::serialize(&self.world).expect("rapier's world serializes")
    }

    /// Restore what [`Bodies::save`] wrote (drives and stage time included). The step and
    /// the solver settings stay this build's: a state saved at another time step
    /// (`--start-from` with a changed `[time]`) goes on at the scene's step, as the grains
    /// do. Rapier would otherwise keep the saved step and move the bodies that many times
    /// faster than the grains around them.
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), String> {
        let w: World = bincode::deserialize(bytes)
            .map_err(|e| format!("the rigid bodies' state does not decode: {e}"))?;
        if w.bodies.len() != self.handles.len() || w.joints.len() != self.joint_handles.len() {
            return Err(format!(
                "the checkpoint holds {} bodies and {} joints, the scene {} and {}",
                w.bodies.len(),
                w.joints.len(),
                self.handles.len(),
                self.joint_handles.len()
            ));
        }
        let params = self.world.params;
        self.world = w;
        self.world.params = params;
        self.pipeline = PhysicsPipeline::new();
        Ok(())
    }
}
