//! Validation of a parsed scene: every check whose error names the file, the key, the
//! value and what is allowed. One function per table, called in a fixed order, so the
//! first error a bad scene reports is always the same one.

use super::{
    CompareSpec, MotionSpec, ParticleSpec, RadiusSpec, Scene, SceneError, StageSpec, StepSpec,
    WallSpec,
};
use super::{End, JointKindName, BOX_FACES, SCENE_VERSION};
use crate::Vec3;

impl Scene {
    fn positive(&self, key: String, v: f64) -> Result<(), SceneError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.e(key, v, "must be a finite number > 0"))
        }
    }

    fn in_range(
        &self,
        key: String,
        v: f64,
        lo: f64,
        hi: f64,
        what: &str,
    ) -> Result<(), SceneError> {
        if v.is_finite() && v >= lo && v <= hi {
            Ok(())
        } else {
            // Values far from 1 in exponent form: [1e3, 1e13], not [1000, 10000000000000].
            let b = |x: f64| {
                if x != 0.0 && !(1e-3..1e5).contains(&x.abs()) {
                    format!("{x:e}")
                } else {
                    format!("{x}")
                }
            };
            Err(self.e(
                key,
                b(v),
                format!("must lie in [{}, {}] ({what})", b(lo), b(hi)),
            ))
        }
    }

    /// A length of a body (a radius, a sleeve's length or wall thickness) \[m\]: from a
    /// nanometre to a kilometre. Beyond these, masses, stiffnesses and contact times
    /// under- or overflow (a radius of 1e300 m gave an infinite mass).
    fn length(&self, key: String, v: f64) -> Result<(), SceneError> {
        self.in_range(
            key,
            v,
            1e-9,
            1e3,
            "a length in m, from a nanometre to a kilometre",
        )
    }

    /// A Young's modulus \[Pa\]: from a gel (1 kPa) to ten times diamond. Beyond these the
    /// Rayleigh time, and with it the step, is not a number a run can use (5e-324 Pa gave
    /// an infinite step).
    fn modulus(&self, key: String, v: f64) -> Result<(), SceneError> {
        self.in_range(
            key,
            v,
            1e3,
            1e13,
            "a Young's modulus in Pa, from a soft gel to ten times diamond",
        )
    }

    /// A density \[kg/m³\]: from a light foam (1) to ten times osmium (1e5).
    fn density(&self, key: String, v: f64) -> Result<(), SceneError> {
        self.in_range(
            key,
            v,
            1.0,
            1e5,
            "a density in kg/m³, from a light foam to ten times osmium",
        )
    }

    /// A vector under `key` must have three finite components (`unit` names them).
    fn finite3(&self, key: String, v: &[f64; 3], unit: &str) -> Result<(), SceneError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.e(
                key,
                format!("{v:?}"),
                format!("three finite numbers ({unit})"),
            ))
        }
    }

    /// A direction under `key`: finite and not zero.
    fn direction(&self, key: String, v: &[f64; 3]) -> Result<(), SceneError> {
        self.finite3(key.clone(), v, "a direction")?;
        if Vec3::from(*v).norm() == 0.0 {
            return Err(self.e(key, format!("{v:?}"), "must be a non-zero vector"));
        }
        Ok(())
    }

    /// A wall's or an interaction's friction and restitution overrides, in the materials'
    /// ranges (`key` makes the keys).
    fn check_surface(
        &self,
        key: impl Fn(&str) -> String,
        friction: Option<f64>,
        restitution: Option<f64>,
    ) -> Result<(), SceneError> {
        if let Some(mu) = friction {
            self.in_range(key("friction"), mu, 0.0, 10.0, "Coulomb coefficient")?;
        }
        if let Some(e) = restitution {
            self.in_range(key("restitution"), e, 1e-6, 1.0, "0 < e ≤ 1")?;
        }
        Ok(())
    }

    /// `name` under `key` must be one of the walls the scene builds.
    fn wall_ref(&self, key: String, name: &str) -> Result<(), SceneError> {
        let walls = self.wall_names();
        if walls.iter().any(|w| w == name) {
            Ok(())
        } else {
            Err(self.e(
                key,
                format!("\"{name}\""),
                format!("a wall name ({})", walls.join(", ")),
            ))
        }
    }

    /// `name` under `key` must differ from every `earlier` name of its table (`why`
    /// says so and why it matters).
    /// `name` is a plain file name: it becomes part of a path (`runs/<name>`,
    /// `state_<stage>.bin`, `wall_<wall>.vtu`), so it may hold only letters, digits, `_`,
    /// `-` and `.`, not start with `.`, and have 1 to 100 characters.
    fn plain_name(&self, key: String, name: &str) -> Result<(), SceneError> {
        let ok = (1..=100).contains(&name.len())
            && !name.starts_with('.')
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'));
        if ok {
            return Ok(());
        }
        Err(self.e(
            key,
            format!("{name:?}"),
            "a plain file name (it names files and folders): 1 to 100 letters, digits, `_`, `-` or `.`, not starting with `.`",
        ))
    }

    fn unique<'a>(
        &self,
        key: String,
        name: &str,
        mut earlier: impl Iterator<Item = &'a str>,
        why: &str,
    ) -> Result<(), SceneError> {
        if earlier.any(|o| o == name) {
            return Err(self.e(key, format!("\"{name}\""), why));
        }
        Ok(())
    }

    /// The array `table` (`materials`, `particles`) must have an entry.
    fn at_least_one(&self, table: &str, len: usize) -> Result<(), SceneError> {
        if len == 0 {
            return Err(self.e(
                table,
                "[]",
                format!("at least one [[{table}]] entry is needed"),
            ));
        }
        Ok(())
    }

    /// A membrane named under `key` must be one of the scene's `[[membranes]]`.
    fn membrane_ref(&self, key: String, name: &str) -> Result<usize, SceneError> {
        let f = &self.file;
        if let Some(m) = f.membranes.iter().position(|m| m.name == name) {
            return Ok(m);
        }
        let names: Vec<&str> = f.membranes.iter().map(|m| m.name.as_str()).collect();
        Err(self.e(
            key,
            format!("\"{name}\""),
            format!(
                "a membrane name ({})",
                if names.is_empty() {
                    "the scene has none".to_string()
                } else {
                    names.join(", ")
                }
            ),
        ))
    }

    /// An axis-aligned box `min`–`max` under `key` (`KEY.max.q` names a bad corner)
    /// must have `max > min` along each axis.
    fn check_box(&self, key: &str, min: &[f64; 3], max: &[f64; 3]) -> Result<(), SceneError> {
        self.finite3(format!("{key}.min"), min, "a corner in m")?;
        self.finite3(format!("{key}.max"), max, "a corner in m")?;
        for q in 0..3 {
            if max[q] <= min[q] {
                return Err(self.e(
                    format!("{key}.max.{q}"),
                    max[q],
                    format!("must exceed min.{q} = {}", min[q]),
                ));
            }
        }
        Ok(())
    }

    /// Every check, table by table, in the order their errors are reported.
    pub(super) fn validate(&self) -> Result<(), SceneError> {
        self.check_version_time()?;
        self.check_names()?;
        self.check_neighbor_limits()?;
        self.check_materials()?;
        self.check_interactions()?;
        self.check_particles()?;
        self.check_walls()?;
        self.check_stages()?;
        self.check_insert_scales()?;
        self.check_membranes()?;
        self.check_bodies()?;
        self.check_stage_refs()?;
        self.check_probes()?;
        self.check_crosscheck()?;
        self.check_stress_box()?;
        self.check_experiment()
    }

    /// The names that become file names: the scene's, each stage's and each wall's.
    fn check_names(&self) -> Result<(), SceneError> {
        let f = &self.file;
        if let Some(n) = &f.name {
            self.plain_name("name".into(), n)?;
        }
        for (k, s) in f.stages.iter().enumerate() {
            self.plain_name(format!("stages.{k}.name"), &s.name)?;
        }
        for (k, w) in f.walls.iter().enumerate() {
            self.plain_name(format!("walls.{k}.name"), w.surface().name)?;
        }
        Ok(())
    }

    /// `version` and `[time]`.
    fn check_version_time(&self) -> Result<(), SceneError> {
        let f = &self.file;
        if f.version != SCENE_VERSION {
            return Err(self.e(
                "version",
                f.version,
                format!("this jamdem reads scene version {SCENE_VERSION}"),
            ));
        }
        match &f.time.step {
            StepSpec::Fixed(dt) => self.positive("time.step".into(), *dt)?,
            StepSpec::Auto(s) if s == "auto" => {}
            StepSpec::Auto(s) => {
                return Err(self.e(
                    "time.step",
                    format!("\"{s}\""),
                    "a number of seconds > 0 or \"auto\"",
                ))
            }
        }
        self.in_range(
            "time.safety".into(),
            f.time.safety,
            1e-3,
            1.0,
            "fraction of the Rayleigh time",
        )?;
        self.in_range(
            "time.mass_scale".into(),
            f.time.mass_scale,
            1.0,
            1e8,
            "mass scaling factor (1 = real inertia)",
        )?;
        self.finite3("gravity".into(), &f.gravity, "an acceleration in m/s²")
    }

    /// `[neighbor]` and `[limits]`.
    fn check_neighbor_limits(&self) -> Result<(), SceneError> {
        let f = &self.file;
        if let Some(s) = f.neighbor.skin {
            self.positive("neighbor.skin".into(), s)?;
        }
        self.positive(
            "limits.max_overlap_ratio".into(),
            f.limits.max_overlap_ratio,
        )?;
        self.in_range(
            "limits.max_overlap_ratio_membrane".into(),
            f.limits.max_overlap_ratio_membrane,
            1e-6,
            1.0,
            "overlap bound of membrane contacts, a fraction of the node radius",
        )?;
        self.positive(
            "limits.max_step_travel_ratio".into(),
            f.limits.max_step_travel_ratio,
        )
    }

    /// `[[materials]]`.
    fn check_materials(&self) -> Result<(), SceneError> {
        let f = &self.file;
        self.at_least_one("materials", f.materials.len())?;
        for (k, m) in f.materials.iter().enumerate() {
            let key = |s: &str| format!("materials.{k}.{s}");
            self.modulus(key("young"), m.young)?;
            self.in_range(
                key("poisson"),
                m.poisson,
                -0.99,
                0.5,
                "Poisson ratio of a stable isotropic solid",
            )?;
            self.density(key("density"), m.density)?;
            self.in_range(
                key("friction"),
                m.friction,
                0.0,
                10.0,
                "Coulomb coefficient",
            )?;
            self.in_range(key("restitution"), m.restitution, 1e-6, 1.0, "0 < e ≤ 1")?;
            self.in_range(
                key("rolling_friction"),
                m.rolling_friction,
                0.0,
                1.0,
                "rolling coefficient",
            )?;
            if m.name == "rigid" {
                return Err(self.e(
                    key("name"),
                    "\"rigid\"",
                    "`rigid` is reserved for walls of infinite stiffness",
                ));
            }
            self.unique(
                key("name"),
                &m.name,
                f.materials[..k].iter().map(|o| o.name.as_str()),
                "material names must be unique",
            )?;
        }
        Ok(())
    }

    /// `[[interactions]]`.
    fn check_interactions(&self) -> Result<(), SceneError> {
        for (k, it) in self.file.interactions.iter().enumerate() {
            if it.materials.len() != 2 {
                return Err(self.e(
                    format!("interactions.{k}.materials"),
                    format!("{:?}", it.materials),
                    "two material names: the pair the values are for",
                ));
            }
            for (q, name) in it.materials.iter().enumerate() {
                self.material_index(format!("interactions.{k}.materials.{q}"), name)?;
            }
            self.in_range(
                format!("interactions.{k}.friction"),
                it.friction,
                0.0,
                10.0,
                "Coulomb coefficient",
            )?;
            self.in_range(
                format!("interactions.{k}.restitution"),
                it.restitution,
                1e-6,
                1.0,
                "0 < e ≤ 1",
            )?;
            self.in_range(
                format!("interactions.{k}.rolling_friction"),
                it.rolling_friction,
                0.0,
                1.0,
                "rolling coefficient",
            )?;
        }
        Ok(())
    }

    /// What the two random fills share: material, radii, count or packing, insertion
    /// scale (`key` makes the keys).
    fn check_random_fill(
        &self,
        key: impl Fn(&str) -> String,
        p: &ParticleSpec,
    ) -> Result<(), SceneError> {
        let (ParticleSpec::RandomBox {
            material,
            radius,
            count,
            packing,
            insert_scale,
            ..
        }
        | ParticleSpec::RandomCylinder {
            material,
            radius,
            count,
            packing,
            insert_scale,
            ..
        }) = p
        else {
            unreachable!("called on random fills only")
        };
        self.material_index(key("material"), material)?;
        self.check_radius(&key, radius)?;
        self.check_fill(&key, count, packing, *insert_scale)
    }

    /// The radii of a generated `[[particles]]` entry (`key` makes its keys).
    fn check_radius(&self, key: impl Fn(&str) -> String, r: &RadiusSpec) -> Result<(), SceneError> {
        match r {
            RadiusSpec::Fixed(v) => self.length(key("radius"), *v),
            RadiusSpec::Uniform { min, max } => {
                self.length(key("radius.min"), *min)?;
                self.length(key("radius.max"), *max)?;
                if max < min {
                    return Err(self.e(
                        key("radius.max"),
                        max,
                        format!("must be ≥ radius.min = {min}"),
                    ));
                }
                Ok(())
            }
        }
    }

    /// How many spheres a random fill asks for, and its insertion scale.
    fn check_fill(
        &self,
        key: impl Fn(&str) -> String,
        count: &Option<u32>,
        packing: &Option<f64>,
        scale: f64,
    ) -> Result<(), SceneError> {
        match (count, packing) {
            (Some(_), None) => {}
            (None, Some(phi)) => self.in_range(
                key("packing"),
                *phi,
                1e-6,
                0.74,
                "packing fraction of the full-size spheres (below close packing, 0.74)",
            )?,
            _ => {
                return Err(self.e(
                    key("count"),
                    "",
                    "give either `count` (spheres) or `packing` (target fraction), not both",
                ))
            }
        }
        self.in_range(
            key("insert_scale"),
            scale,
            0.05,
            1.0,
            "fraction of the radius at insertion",
        )
    }

    /// `[[particles]]`.
    fn check_particles(&self) -> Result<(), SceneError> {
        let f = &self.file;
        self.at_least_one("particles", f.particles.len())?;
        for (k, p) in f.particles.iter().enumerate() {
            let key = |s: &str| format!("particles.{k}.{s}");
            match p {
                ParticleSpec::List { material, spheres } => {
                    self.material_index(key("material"), material)?;
                    for (q, s) in spheres.iter().enumerate() {
                        let key = |x: &str| key(&format!("spheres.{q}.{x}"));
                        self.finite3(key("pos"), &s.pos, "a position in m")?;
                        self.length(key("radius"), s.radius)?;
                        self.finite3(key("vel"), &s.vel, "a velocity in m/s")?;
                        self.finite3(key("omega"), &s.omega, "a spin in rad/s")?;
                    }
                }
                ParticleSpec::Lattice {
                    material,
                    origin,
                    spacing,
                    radius,
                    vel,
                    ..
                } => {
                    self.material_index(key("material"), material)?;
                    self.finite3(key("origin"), origin, "a position in m")?;
                    self.length(key("radius"), *radius)?;
                    self.finite3(key("spacing"), spacing, "spacings in m")?;
                    self.finite3(key("vel"), vel, "a velocity in m/s")?;
                    for (q, s) in spacing.iter().enumerate() {
                        if *s < 2.0 * radius {
                            return Err(self.e(
                                key(&format!("spacing.{q}")),
                                s,
                                format!(
                                    "must be ≥ 2 × radius = {} so spheres do not overlap",
                                    2.0 * radius
                                ),
                            ));
                        }
                    }
                }
                ParticleSpec::RandomBox { min, max, .. } => {
                    self.check_random_fill(key, p)?;
                    self.check_box(&format!("particles.{k}"), min, max)?;
                }
                ParticleSpec::RandomCylinder {
                    base,
                    cylinder_radius,
                    length,
                    ..
                } => {
                    self.check_random_fill(key, p)?;
                    self.finite3(key("base"), base, "a position in m")?;
                    self.length(key("cylinder_radius"), *cylinder_radius)?;
                    self.length(key("length"), *length)?;
                }
                ParticleSpec::File { material, .. } => {
                    self.material_index(key("material"), material)?;
                }
            }
        }
        Ok(())
    }

    /// `[[walls]]`.
    fn check_walls(&self) -> Result<(), SceneError> {
        let f = &self.file;
        for (k, w) in f.walls.iter().enumerate() {
            let key = |s: &str| format!("walls.{k}.{s}");
            match w {
                WallSpec::Plane { point, normal, .. } => {
                    self.finite3(key("point"), point, "a position in m")?;
                    self.direction(key("normal"), normal)?;
                }
                WallSpec::Cylinder {
                    base,
                    axis,
                    radius,
                    length,
                    ..
                } => {
                    self.finite3(key("base"), base, "a position in m")?;
                    self.direction(key("axis"), axis)?;
                    self.length(key("radius"), *radius)?;
                    self.length(key("length"), *length)?;
                }
                WallSpec::Mesh { scale, .. } => {
                    self.positive(key("scale"), *scale)?;
                }
                WallSpec::Box { min, max, open, .. } => {
                    self.check_box(&format!("walls.{k}"), min, max)?;
                    for (q, o) in open.iter().enumerate() {
                        if !BOX_FACES.contains(&o.as_str()) {
                            return Err(self.e(
                                key(&format!("open.{q}")),
                                format!("\"{o}\""),
                                format!("a box face: one of {BOX_FACES:?}"),
                            ));
                        }
                    }
                }
            }
            let surface = w.surface();
            self.check_surface(key, surface.friction, surface.restitution)?;
            let material = surface.material;
            if material != "rigid" {
                self.material_index(key("material"), material)?;
            }
            let earlier: Vec<String> = f.walls[..k].iter().flat_map(|o| o.names()).collect();
            if let Some(dup) = w.names().into_iter().find(|n| earlier.contains(n)) {
                return Err(self.e(
                    key("name"),
                    format!("\"{dup}\""),
                    "wall names must be unique (a box's faces are NAME_xlo … NAME_zhi)",
                ));
            }
        }
        Ok(())
    }

    /// `[[stages]]`: end conditions, stage settings and wall motions.
    fn check_stages(&self) -> Result<(), SceneError> {
        let f = &self.file;
        if f.stages.is_empty() {
            return Err(self.e("stages", "[]", "at least one [[stages]] entry is needed"));
        }
        for (k, s) in f.stages.iter().enumerate() {
            let key = |x: &str| format!("stages.{k}.{x}");
            let ends =
                s.duration.is_some() as u8 + s.steps.is_some() as u8 + s.until.is_some() as u8;
            // A stage that drives a body on a triangle may leave its end to the triangle.
            let triangle = s.bodies.values().any(|b| b.stroke.is_some());
            if ends > 1 || (ends == 0 && !triangle) {
                return Err(self.e(
                    format!("stages.{k}"),
                    format!("\"{}\"", s.name),
                    "needs exactly one end condition: `duration` [s], `steps`, or an `until` table (or none, where a body drives a `stroke` at a `speed`: the stage then lasts the triangle)",
                ));
            }
            if let Some(d) = s.duration {
                self.positive(key("duration"), d)?;
            }
            self.check_stage_settings(k, s)?;
            if s.steps == Some(0) {
                return Err(self.e(key("steps"), 0, "must be ≥ 1"));
            }
            if let Some(u) = &s.until {
                if u.kinetic_energy_below.is_none()
                    && u.unbalanced_force_below.is_none()
                    && u.servo_error_below.is_none()
                {
                    return Err(self.e(
                        key("until"),
                        "",
                        "needs `kinetic_energy_below` [J], `unbalanced_force_below` [-] and/or `servo_error_below` [-]",
                    ));
                }
                for (name, v) in [
                    ("kinetic_energy_below", u.kinetic_energy_below),
                    ("unbalanced_force_below", u.unbalanced_force_below),
                    ("servo_error_below", u.servo_error_below),
                ] {
                    if let Some(v) = v {
                        self.positive(key(&format!("until.{name}")), v)?;
                    }
                }
                self.positive(key("until.max_duration"), u.max_duration)?;
                if u.check_every == 0 {
                    return Err(self.e(key("until.check_every"), 0, "must be ≥ 1 step"));
                }
            }
            for (wname, m) in &s.walls {
                self.check_stage_wall(k, wname, m)?;
            }
            self.unique(
                key("name"),
                &s.name,
                f.stages[..k].iter().map(|o| o.name.as_str()),
                "stage names must be unique (they name the summary's reports and state_NAME.bin)",
            )?;
        }
        Ok(())
    }

    /// Stage `k`'s friction, rolling friction and grain growth.
    fn check_stage_settings(&self, k: usize, s: &StageSpec) -> Result<(), SceneError> {
        let key = |x: &str| format!("stages.{k}.{x}");
        if let Some(mu) = s.friction {
            self.in_range(
                key("friction"),
                mu,
                0.0,
                10.0,
                "friction coefficient of the stage",
            )?;
        }
        if let Some(mu_r) = s.rolling_friction {
            self.in_range(
                key("rolling_friction"),
                mu_r,
                0.0,
                1.0,
                "rolling coefficient of the stage",
            )?;
        }
        if let Some(r) = s.radius_scale {
            self.in_range(
                key("radius_scale"),
                r,
                1e-3,
                1.0,
                "grain radius scale at the stage end",
            )?;
            if s.duration.is_none() {
                return Err(self.e(
                    key("radius_scale"),
                    r,
                    "grains grow over the stage's `duration`: give `duration` [s] as its end condition",
                ));
            }
        }
        Ok(())
    }

    /// The motion of wall `wname` in stage `k`: a servo, a velocity or a program.
    fn check_stage_wall(&self, k: usize, wname: &str, m: &MotionSpec) -> Result<(), SceneError> {
        let wkey = format!("stages.{k}.walls.{wname}");
        let names = self.wall_names();
        if !names.iter().any(|n| n == wname) {
            return Err(self.e(wkey, "", format!("no wall of that name; walls: {names:?}")));
        }
        if let Some(sv) = &m.servo {
            let plane = self.file.walls.iter().any(|w| {
                matches!(w, WallSpec::Plane { name, .. } if name == wname)
                    || matches!(w, WallSpec::Box { name, .. } if wname.starts_with(&format!("{name}_")))
            });
            if !plane || m.velocity.is_some() || m.times.is_some() {
                return Err(self.e(
                    format!("{wkey}.servo"),
                    "",
                    "a servo drives a plane alone: no `velocity` or program beside it",
                ));
            }
            self.positive(format!("{wkey}.servo.gain"), sv.gain)?;
            self.positive(format!("{wkey}.servo.max_speed"), sv.max_speed)?;
            if !sv.force.is_finite() {
                return Err(self.e(
                    format!("{wkey}.servo.force"),
                    sv.force,
                    "a finite force in N",
                ));
            }
            return Ok(());
        }
        self.check_path(&wkey, &m.velocity, &m.times, &m.displacements)
    }

    /// A body's triangle under `bkey`: a non-zero finite `stroke` and a positive `speed`,
    /// and no other path.
    fn check_triangle(
        &self,
        bkey: &str,
        d: &crate::scene::spec::BodyStageSpec,
    ) -> Result<(), SceneError> {
        if d.velocity.is_some() || d.times.is_some() || d.displacements.is_some() {
            return Err(self.e(bkey, "", "give a triangle (`stroke` and `speed`) or another path (`velocity`, or `times` and `displacements`), not both"));
        }
        let Some(l) = d.stroke else {
            return Err(self.e(
                format!("{bkey}.speed"),
                "",
                "a triangle needs `stroke = [dx, dy, dz]` [m] beside `speed`",
            ));
        };
        self.finite3(format!("{bkey}.stroke"), &l, "a displacement in m")?;
        if l == [0.0; 3] {
            return Err(self.e(
                format!("{bkey}.stroke"),
                format!("{l:?}"),
                "a non-zero displacement in m",
            ));
        }
        match d.speed {
            Some(v) if v.is_finite() && v > 0.0 => Ok(()),
            Some(v) => Err(self.e(format!("{bkey}.speed"), v, "a speed > 0 in m/s")),
            None => Err(self.e(
                format!("{bkey}.stroke"),
                "",
                "a triangle needs `speed` [m/s] beside `stroke`",
            )),
        }
    }

    /// A prescribed path under `key`: a `velocity`, or `times` with as many
    /// `displacements`.
    fn check_path(
        &self,
        wkey: &str,
        velocity: &Option<[f64; 3]>,
        times: &Option<Vec<f64>>,
        displacements: &Option<Vec<[f64; 3]>>,
    ) -> Result<(), SceneError> {
        match (velocity, times, displacements) {
            (Some(v), None, None) => {
                self.finite3(format!("{wkey}.velocity"), v, "a velocity in m/s")?;
            }
            (None, Some(t), Some(d)) => {
                if t.len() < 2 || t.len() != d.len() {
                    return Err(self.e(
                        format!("{wkey}.times"),
                        format!("{t:?}"),
                        format!(
                            "needs ≥ 2 times and as many displacements (got {})",
                            d.len()
                        ),
                    ));
                }
                if t[0] != 0.0
                    || t.iter().any(|x| !x.is_finite())
                    || t.windows(2).any(|w| w[1] <= w[0])
                {
                    return Err(self.e(
                        format!("{wkey}.times"),
                        format!("{t:?}"),
                        "must start at 0 and increase strictly, in finite seconds",
                    ));
                }
                for (q, x) in d.iter().enumerate() {
                    self.finite3(
                        format!("{wkey}.displacements.{q}"),
                        x,
                        "a displacement in m",
                    )?;
                }
            }
            _ => {
                return Err(self.e(
                    wkey,
                    "",
                    "give either `velocity = [vx, vy, vz]` or both `times` and `displacements`",
                ))
            }
        }
        Ok(())
    }

    /// `bodies` under `table` (a joint or a pusher): two different `[[bodies]]` names.
    fn two_bodies(&self, table: &str, bodies: &[String; 2]) -> Result<(), SceneError> {
        for (q, n) in bodies.iter().enumerate() {
            self.known_body(format!("{table}.bodies.{q}"), n)?;
        }
        if bodies[0] == bodies[1] {
            return Err(self.e(
                format!("{table}.bodies"),
                format!("{bodies:?}"),
                "two different bodies",
            ));
        }
        Ok(())
    }

    /// `name` under `key` names a `[[bodies]]` entry.
    fn known_body(&self, key: String, name: &str) -> Result<(), SceneError> {
        let f = &self.file;
        if f.bodies.iter().any(|b| b.name == name) {
            return Ok(());
        }
        let known: Vec<&str> = f.bodies.iter().map(|b| b.name.as_str()).collect();
        Err(self.e(
            key,
            name,
            format!("no body of that name; bodies: {known:?}"),
        ))
    }

    /// An `absorber` experiment: an `actuator` that is a `[[pushers]]` name, a `plate`
    /// that is a `[[bodies]]` name, a `joint` (if given) that is a `[[joints]]` name, and
    /// no `platens`.
    fn check_absorber(&self, x: &super::ExperimentSpec) -> Result<(), SceneError> {
        let f = &self.file;
        if x.platens.is_some() {
            return Err(self.e(
                "experiment.platens",
                "",
                "an `absorber` has no platens: it names its `actuator`, `plate` and `joint`",
            ));
        }
        let names = |v: Vec<&str>| format!("{v:?}");
        match &x.actuator {
            Some(a) if f.pushers.iter().any(|p| &p.name == a) => {}
            a => {
                return Err(self.e(
                    "experiment.actuator",
                    a.as_deref().unwrap_or(""),
                    format!(
                        "the actuator's loading element, a [[pushers]] name: {}",
                        names(f.pushers.iter().map(|p| p.name.as_str()).collect())
                    ),
                ))
            }
        }
        match &x.plate {
            Some(b) => self.known_body("experiment.plate".into(), b)?,
            None => {
                return Err(self.e(
                    "experiment.plate",
                    "",
                    "the body whose tilt is the device's, a [[bodies]] name",
                ))
            }
        }
        if let Some(j) = &x.joint {
            if !f.joints.iter().any(|k| &k.name == j) {
                return Err(self.e(
                    "experiment.joint",
                    j,
                    format!(
                        "a [[joints]] name: {}",
                        names(f.joints.iter().map(|k| k.name.as_str()).collect())
                    ),
                ));
            }
        }
        Ok(())
    }

    /// `[[bodies]]`, `[[joints]]` and `[[pushers]]`: positive mass and inertias, finite positions,
    /// unique names, carried walls that exist (planes, cylinders or meshes, one body
    /// each, with no stage motion of their own), joints between two named bodies with the
    /// anchor and axis their kind needs, and stage drives of named bodies.
    fn check_bodies(&self) -> Result<(), SceneError> {
        let f = &self.file;
        let names = self.wall_names();
        for (k, b) in f.bodies.iter().enumerate() {
            let key = |s: &str| format!("bodies.{k}.{s}");
            self.plain_name(key("name"), &b.name)?;
            self.unique(
                key("name"),
                &b.name,
                f.bodies[..k].iter().map(|o| o.name.as_str()),
                "body names must be unique (joints and stages name them)",
            )?;
            self.positive(key("mass"), b.mass)?;
            for (q, &i) in b.inertia.iter().enumerate() {
                self.positive(format!("bodies.{k}.inertia.{q}"), i)?;
            }
            self.finite3(key("centre"), &b.centre, "a position in m")?;
            for (q, w) in b.walls.iter().enumerate() {
                let wkey = format!("bodies.{k}.walls.{q}");
                if !names.iter().any(|n| n == w) {
                    return Err(self.e(wkey, w, format!("no wall of that name; walls: {names:?}")));
                }
                if f.bodies[..k].iter().any(|o| o.walls.contains(w)) {
                    return Err(self.e(wkey, w, "a wall rides on one body only"));
                }
                for (s, st) in f.stages.iter().enumerate() {
                    if st.walls.contains_key(w) {
                        return Err(self.e(
                            format!("stages.{s}.walls.{w}"),
                            "",
                            format!("wall \"{w}\" rides on body \"{}\": move the body instead (stages.{s}.bodies.{})", b.name, b.name),
                        ));
                    }
                }
            }
        }
        for (k, j) in f.joints.iter().enumerate() {
            let key = |s: &str| format!("joints.{k}.{s}");
            self.plain_name(key("name"), &j.name)?;
            self.two_bodies(&format!("joints.{k}"), &j.bodies)?;
            let spring = j.kind == JointKindName::Spring;
            match (spring, j.anchor, j.anchors) {
                (false, Some(a), None) => self.finite3(key("anchor"), &a, "a position in m")?,
                (true, None, Some([a, b])) => {
                    self.finite3(key("anchors.0"), &a, "a position in m")?;
                    self.finite3(key("anchors.1"), &b, "a position in m")?;
                }
                (false, ..) => {
                    return Err(self.e(key("anchor"), "", "give the joint's point `anchor = [x, y, z]` (m), and no `anchors`"))
                }
                (true, ..) => {
                    return Err(self.e(key("anchors"), "", "a spring joint links two points: give `anchors = [[x, y, z], [x, y, z]]` (m), and no `anchor`"))
                }
            }
            let axial = matches!(j.kind, JointKindName::Revolute | JointKindName::Prismatic);
            match (axial, &j.axis) {
                (true, Some(a)) => self.direction(key("axis"), a)?,
                (true, None) => {
                    return Err(self.e(
                        key("axis"),
                        "",
                        "a hinge or a slider needs its `axis = [x, y, z]`",
                    ))
                }
                (false, Some(_)) => {
                    return Err(self.e(
                        key("axis"),
                        "",
                        "only `revolute` and `prismatic` joints take an axis",
                    ))
                }
                (false, None) => {}
            }
            if let Some(st) = j.stiffness {
                self.positive(key("stiffness"), st)?;
            } else if spring {
                return Err(self.e(
                    key("stiffness"),
                    "",
                    "a spring joint needs its `stiffness` (N/m)",
                ));
            }
            if !(j.damping.is_finite() && j.damping >= 0.0) {
                return Err(self.e(
                    key("damping"),
                    j.damping,
                    "a damping ≥ 0 (N·s/m or N·m·s/rad)",
                ));
            }
            if let Some(r) = j.rest {
                if !spring {
                    return Err(self.e(key("rest"), r, "only a `spring` joint has a rest length"));
                }
                if !(r.is_finite() && r >= 0.0) {
                    return Err(self.e(key("rest"), r, "a rest length ≥ 0 in m"));
                }
            }
        }
        for (k, p) in f.pushers.iter().enumerate() {
            let key = |s: &str| format!("pushers.{k}.{s}");
            self.plain_name(key("name"), &p.name)?;
            self.two_bodies(&format!("pushers.{k}"), &p.bodies)?;
            self.finite3(key("face"), &p.face, "a position in m")?;
            self.direction(key("normal"), &p.normal)?;
            self.finite3(key("point"), &p.point, "a position in m")?;
            self.positive(key("stiffness"), p.stiffness)?;
            if !(p.damping.is_finite() && p.damping >= 0.0) {
                return Err(self.e(key("damping"), p.damping, "a damping ≥ 0 in N·s/m"));
            }
        }
        for (s, st) in f.stages.iter().enumerate() {
            for (name, d) in &st.bodies {
                let bkey = format!("stages.{s}.bodies.{name}");
                self.known_body(bkey.clone(), name)?;
                let triangle = d.stroke.is_some() || d.speed.is_some();
                let path = d.velocity.is_some()
                    || d.times.is_some()
                    || d.displacements.is_some()
                    || triangle;
                match (d.drive, path) {
                    (Some(_), true) => {
                        return Err(self.e(bkey, "", "give either `drive` (\"free\" or \"fixed\") or a path (`velocity`, `times` and `displacements`, or `stroke` and `speed`), not both"))
                    }
                    (None, false) => {
                        return Err(self.e(bkey, "", "give `drive = \"free\"` or `\"fixed\"`, or a path (`velocity`, `times` and `displacements`, or `stroke` and `speed`)"))
                    }
                    (_, true) if triangle => self.check_triangle(&bkey, d)?,
                    (_, true) => self.check_path(&bkey, &d.velocity, &d.times, &d.displacements)?,
                    _ => {}
                }
                if let Some(sm) = d.smooth {
                    if !(sm.is_finite() && sm >= 0.0) {
                        return Err(self.e(format!("{bkey}.smooth"), sm, "a window ≥ 0 s"));
                    }
                    if d.times.is_none() && !triangle {
                        return Err(self.e(format!("{bkey}.smooth"), sm, "smooths a program (`times` and `displacements`) or a triangle (`stroke` and `speed`) only"));
                    }
                }
            }
        }
        Ok(())
    }

    /// Every generator inserts at the same `insert_scale` (grains grow together).
    fn check_insert_scales(&self) -> Result<(), SceneError> {
        let scales: Vec<f64> = self
            .file
            .particles
            .iter()
            .map(|p| match p {
                ParticleSpec::RandomBox { insert_scale, .. }
                | ParticleSpec::RandomCylinder { insert_scale, .. } => *insert_scale,
                _ => 1.0,
            })
            .collect();
        if let Some(k) = scales.iter().position(|s| *s != scales[0]) {
            return Err(self.e(
                format!("particles.{k}.insert_scale"),
                scales[k],
                format!(
                    "the same for every [[particles]] entry (grains grow together; particles.0 has {})",
                    scales[0]
                ),
            ));
        }
        Ok(())
    }

    /// `[[membranes]]`.
    fn check_membranes(&self) -> Result<(), SceneError> {
        for (k, m) in self.file.membranes.iter().enumerate() {
            let key = |s: &str| format!("membranes.{k}.{s}");
            self.finite3(key("base"), &m.base, "a position in m")?;
            if !m.pressure.is_finite() {
                return Err(self.e(key("pressure"), m.pressure, "a finite pressure in Pa"));
            }
            self.unique(
                key("name"),
                &m.name,
                self.file.membranes[..k].iter().map(|o| o.name.as_str()),
                "membrane names must be unique (they name output columns and stage entries)",
            )?;
            for (name, v) in [
                ("radius", m.radius),
                ("length", m.length),
                ("thickness", m.thickness),
            ] {
                self.length(key(name), v)?;
            }
            self.modulus(key("young"), m.young)?;
            self.density(key("density"), m.density)?;
            if let Some(sp) = m.spacing {
                self.length(key("spacing"), sp)?;
                let most = m.radius.min(0.5 * m.length);
                if sp > most {
                    return Err(self.e(
                        key("spacing"),
                        sp,
                        format!(
                            "at most {most} m (the radius and half the length): a coarser lattice is no sleeve (fewer than 7 nodes round a ring or 3 rings along)"
                        ),
                    ));
                }
            }
            self.in_range(
                key("damping"),
                m.damping,
                0.0,
                1.0,
                "damping ratio of the edge dashpots",
            )?;
            if let Some(cl) = &m.clamp_to {
                for (i, w) in cl.iter().enumerate() {
                    self.wall_ref(key(&format!("clamp_to.{i}")), w)?;
                }
            }
        }
        Ok(())
    }

    /// The walls a stage removes and the membranes it sets, by name.
    fn check_stage_refs(&self) -> Result<(), SceneError> {
        let f = &self.file;
        for (k, st) in f.stages.iter().enumerate() {
            for (i, w) in st.remove_walls.iter().enumerate() {
                self.wall_ref(format!("stages.{k}.remove_walls.{i}"), w)?;
            }
            for (name, t) in &st.membranes {
                let key = format!("stages.{k}.membranes.{name}");
                self.membrane_ref(key.clone(), name)?;
                if !(t.ramp.is_finite() && t.ramp >= 0.0) {
                    return Err(self.e(format!("{key}.ramp"), t.ramp, "a duration ≥ 0 s"));
                }
                if let Some(p) = t.pressure.filter(|p| !p.is_finite()) {
                    return Err(self.e(format!("{key}.pressure"), p, "a finite pressure in Pa"));
                }
            }
        }
        Ok(())
    }

    /// `output.probes` (particle ids are checked against the count when the scene is
    /// built).
    fn check_probes(&self) -> Result<(), SceneError> {
        let walls = self.wall_names();
        for (k, p) in self.file.output.probes.iter().enumerate() {
            crate::output::probes::parse(p, &walls, usize::MAX).map_err(|allowed| {
                self.e(format!("output.probes.{k}"), format!("\"{p}\""), allowed)
            })?;
        }
        Ok(())
    }

    /// `[crosscheck]`.
    fn check_crosscheck(&self) -> Result<(), SceneError> {
        let Some(x) = &self.file.crosscheck else {
            return Ok(());
        };
        if x.compare.is_empty() {
            return Err(self.e(
                "crosscheck.compare",
                "[]",
                "at least one [[crosscheck.compare]] entry",
            ));
        }
        for (k, c) in x.compare.iter().enumerate() {
            self.check_compare(k, c)?;
        }
        Ok(())
    }

    /// `crosscheck.compare.k`.
    fn check_compare(&self, k: usize, c: &CompareSpec) -> Result<(), SceneError> {
        let key = |s: &str| format!("crosscheck.compare.{k}.{s}");
        let tol = |name: &str, v: f64| -> Result<(), SceneError> {
            if v.is_finite() && v > 0.0 && v < 1.0 {
                Ok(())
            } else {
                Err(self.e(key(name), v, "a fraction in (0, 1)"))
            }
        };
        match c {
            CompareSpec::Impact {
                b, wall, tolerance, ..
            } => {
                tol("tolerance", *tolerance)?;
                match (b, wall) {
                    (Some(_), None) => {}
                    (None, Some(w)) => self.wall_ref(key("wall"), w)?,
                    _ => {
                        return Err(self.e(
                            key("b"),
                            "",
                            "give exactly one of `b` (a particle id) and `wall` (a wall name)",
                        ))
                    }
                }
            }
            CompareSpec::Rebound {
                quantities,
                tolerance,
                ..
            } => {
                tol("tolerance", *tolerance)?;
                for (i, q) in quantities.iter().enumerate() {
                    if !["vx", "vy", "vz", "wx", "wy", "wz"].contains(&q.as_str()) {
                        return Err(self.e(
                            key(&format!("quantities.{i}")),
                            format!("\"{q}\""),
                            "one of vx vy vz wx wy wz",
                        ));
                    }
                }
            }
            CompareSpec::Curve {
                x: px,
                y: py,
                tolerance,
                ..
            } => {
                tol("tolerance", *tolerance)?;
                let walls = self.wall_names();
                for (name, p) in [("x", px), ("y", py)] {
                    crate::output::probes::parse_axis(p, &walls, usize::MAX)
                        .map_err(|allowed| self.e(key(name), format!("\"{p}\""), allowed))?;
                }
            }
            CompareSpec::Contacts { sliding_tolerance } => {
                tol("sliding_tolerance", *sliding_tolerance)?;
            }
            CompareSpec::Bed {
                packing_tolerance,
                coordination_tolerance,
                region,
            } => {
                tol("packing_tolerance", *packing_tolerance)?;
                tol("coordination_tolerance", *coordination_tolerance)?;
                self.check_box(
                    &format!("crosscheck.compare.{k}.box"),
                    &region.min,
                    &region.max,
                )?;
            }
        }
        Ok(())
    }

    /// `output.stress_box`.
    fn check_stress_box(&self) -> Result<(), SceneError> {
        match &self.file.output.stress_box {
            Some(b) => self.check_box("output.stress_box", &b.min, &b.max),
            None => Ok(()),
        }
    }
}

impl Scene {
    /// `[experiment]`: its membrane and its two platens (distinct plane walls) by name.
    fn check_experiment(&self) -> Result<(), SceneError> {
        let Some(x) = &self.file.experiment else {
            return Ok(());
        };
        self.membrane_ref("experiment.membrane".into(), &x.membrane)?;
        if x.kind == super::ExperimentKind::Absorber {
            return self.check_absorber(x);
        }
        for key in ["actuator", "plate", "joint"] {
            let given = match key {
                "actuator" => x.actuator.is_some(),
                "plate" => x.plate.is_some(),
                _ => x.joint.is_some(),
            };
            if given {
                return Err(self.e(
                    format!("experiment.{key}"),
                    "",
                    "only an `absorber` experiment names an actuator, a plate or a joint",
                ));
            }
        }
        let Some(platens) = &x.platens else {
            return Err(self.e(
                "experiment.platens",
                "",
                "a `vpp` experiment needs `platens = [\"bottom\", \"top\"]` (two plane walls)",
            ));
        };
        let planes = self.plane_names();
        for (i, w) in platens.iter().enumerate() {
            let key = format!("experiment.platens.{i}");
            self.wall_ref(key.clone(), w)?;
            if !planes.contains(w) {
                return Err(self.e(
                    key,
                    format!("\"{w}\""),
                    format!("a plane wall ({})", planes.join(", ")),
                ));
            }
        }
        if platens[0] == platens[1] {
            return Err(self.e(
                "experiment.platens.1",
                format!("\"{}\"", platens[1]),
                "a plane wall other than platens.0 (the bottom and top platens)",
            ));
        }
        Ok(())
    }
}

/// Most steps one stage may take. A settled 8,000-sphere bed runs about 1.5e7
/// particle-steps/s on one core, so 1e10 steps of even a few particles take hours, and a
/// count beyond it comes from a time step or a material far outside its range.
const MAX_STAGE_STEPS: u64 = 10_000_000_000;

/// Shortest time step \[s\]: a femtosecond, far below the Rayleigh time of any grain a
/// scene may hold (time.step = 5e-324 gave `check` an infinite number of steps per
/// contact).
const MIN_STEP: f64 = 1e-15;

/// Longest time step \[s\]: a second is far above any step that resolves a contact
/// between solids (microseconds), and far below where `time` overflows (time.step =
/// 1e300 wrote NaN spins into final.csv).
const MAX_STEP: f64 = 1.0;

impl Scene {
    /// Every stage's step count at the chosen step `dt` \[s\] (a threshold stage's at its
    /// `max_duration`) within [`MAX_STAGE_STEPS`].
    /// Also refuses a time step outside [[`MIN_STEP`], [`MAX_STEP`]] s.
    pub(super) fn check_step_counts(&self, dt: f64) -> Result<(), SceneError> {
        for k in 0..self.file.stages.len() {
            let end = self.stage_end(k);
            let n = end.max_steps(dt);
            if n <= MAX_STAGE_STEPS {
                continue;
            }
            let (key, value) = match &end {
                End::Steps(s) => ("steps", s.to_string()),
                End::Duration(d) => ("duration", d.to_string()),
                End::Until(u) => ("until.max_duration", u.max_duration.to_string()),
            };
            return Err(self.e(
                format!("stages.{k}.{key}"),
                value,
                format!(
                    "at most {MAX_STAGE_STEPS:.0e} steps a stage: at the time step {dt:e} s this stage takes {}; check `time.step`, and the materials' `young` and `density`, which set the Rayleigh time",
                    if n == u64::MAX { "more than 1.8e19".to_string() } else { format!("{n}") }
                ),
            ));
        }
        if !(MIN_STEP..=MAX_STEP).contains(&dt) {
            let (key, what) = match &self.file.time.step {
                StepSpec::Fixed(_) => ("time.step", "the time step"),
                StepSpec::Auto(_) => (
                    "time.step",
                    "the automatic time step (from the materials' `young` and `density`)",
                ),
            };
            return Err(self.e(
                key,
                format!("{dt:e} s"),
                format!("{what} must lie in [{MIN_STEP:e}, {MAX_STEP}] s: a longer step resolves no contact and lets time itself overflow, a shorter one makes every contact time an overflow of steps"),
            ));
        }
        Ok(())
    }
}
