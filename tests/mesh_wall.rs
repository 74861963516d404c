//! Walls: an STL mesh (through parry3d) acts like the plane it lies in, a cylinder
//! holds spheres inside it, and a wall of a material is softer than a rigid one as Hertz says.

use jamdem::scene::Scene;
use std::path::Path;

/// Binary STL of the square [-0.05, 0.05]² at z = 0, two triangles, normal +z.
fn write_square_stl(path: &Path) {
    let mut b = vec![0u8; 80];
    b.extend_from_slice(&2u32.to_le_bytes());
    let tris = [
        [
            [-0.05f32, -0.05, 0.0],
            [0.05, -0.05, 0.0],
            [0.05, 0.05, 0.0],
        ],
        [[-0.05, -0.05, 0.0], [0.05, 0.05, 0.0], [-0.05, 0.05, 0.0]],
    ];
    for t in tris {
        for c in [0.0f32, 0.0, 1.0] {
            b.extend_from_slice(&c.to_le_bytes());
        }
        for v in t {
            for c in v {
                b.extend_from_slice(&c.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0, 0]);
    }
    std::fs::write(path, b).unwrap();
}

fn scene(wall: &str) -> String {
    format!(
        r#"
version = 1
[time]
step = "auto"
safety = 0.05
[[materials]]
name = "pom"
young = 2.9e9
poisson = 0.35
density = 1410.0
restitution = 0.5
[[particles]]
kind = "list"
material = "pom"
spheres = [ {{ pos = [0.001, 0.002, 0.00151], radius = 0.0015, vel = [0.0, 0.0, -1.0] }} ]
{wall}
[[stages]]
name = "drop"
duration = 1e-4
"#
    )
}

/// Final vertical velocity after a 1 m/s drop onto the wall described by `wall`.
fn rebound(dir: &Path, wall: &str) -> f64 {
    let path = dir.join("scene.toml");
    std::fs::write(&path, scene(wall)).unwrap();
    let scene = Scene::load(&path, &[]).unwrap();
    let (mut sim, _) = scene.build().unwrap();
    let steps = (1e-4 / sim.settings.dt).round() as u64;
    sim.step_many(steps).unwrap();
    sim.particles.vel[0].z
}

#[test]
fn stl_square_rebounds_like_the_plane_it_lies_in() {
    let dir = tempfile::tempdir().unwrap();
    write_square_stl(&dir.path().join("square.stl"));
    let plane = rebound(
        dir.path(),
        "[[walls]]\nkind = \"plane\"\nname = \"floor\"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]",
    );
    let mesh = rebound(
        dir.path(),
        "[[walls]]\nkind = \"mesh\"\nname = \"floor\"\npath = \"square.stl\"",
    );
    // The sphere left the wall (contact ~30 µs): it moves up at about e × 1 m/s.
    assert!(plane > 0.4 && plane < 0.6, "plane rebound {plane}");
    // Same geometry, same law: the mesh may differ only by rounding (f32 STL vertices
    // at z = 0 are exact), so 1e-9 relative.
    assert!(
        (mesh - plane).abs() < 1e-9 * plane.abs(),
        "mesh {mesh} vs plane {plane}"
    );
}

#[test]
fn sphere_thrown_at_a_cylinder_from_inside_comes_back() {
    let dir = tempfile::tempdir().unwrap();
    // Cylinder of radius 10 mm along z; the sphere starts 10 µm from the wall (centre at x = 8.49 mm)
    // moving outwards at 1 m/s: it must rebound inwards at about e × 1 m/s.
    let path = dir.path().join("cyl.toml");
    let text = scene(
        "[[walls]]\nkind = \"cylinder\"\nname = \"mould\"\nbase = [0.0, 0.0, -0.05]\naxis = [0.0, 0.0, 1.0]\nradius = 0.01\nlength = 0.1\ncontact = \"inside\"",
    )
    .replace(
        "pos = [0.001, 0.002, 0.00151], radius = 0.0015, vel = [0.0, 0.0, -1.0]",
        "pos = [0.00849, 0.0, 0.0], radius = 0.0015, vel = [1.0, 0.0, 0.0]",
    );
    std::fs::write(&path, text).unwrap();
    let scene = Scene::load(&path, &[]).unwrap();
    let (mut sim, _) = scene.build().unwrap();
    let steps = (1e-4 / sim.settings.dt).round() as u64;
    sim.step_many(steps).unwrap();
    let v = sim.particles.vel[0];
    assert!(v.x < -0.4 && v.x > -0.6, "rebound {v:?}");
    // The wall pushed radially: no tangential or axial velocity appears.
    assert!(v.y.abs() < 1e-9 && v.z.abs() < 1e-9, "{v:?}");
}

/// Peak force of an elastic (e = 1) 1 m/s drop onto a plane of `material`.
fn peak_force(dir: &Path, material: &str) -> f64 {
    let path = dir.join("peak.toml");
    let text = scene(&format!(
        "[[walls]]\nkind = \"plane\"\nname = \"floor\"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\nmaterial = \"{material}\""
    ))
    .replace("restitution = 0.5", "restitution = 1.0");
    std::fs::write(&path, text).unwrap();
    let (mut sim, _) = Scene::load(&path, &[]).unwrap().build().unwrap();
    let mut peak = 0.0f64;
    for _ in 0..(1e-4 / sim.settings.dt).round() as u64 {
        sim.step().unwrap();
        peak = peak.max(-sim.wall_loads()[0].0.z);
    }
    peak
}

#[test]
fn wall_of_a_material_mixes_its_compliance_and_a_rigid_wall_does_not() {
    let dir = tempfile::tempdir().unwrap();
    // Hertz closed form (docs/PHYSICS.md §3) for a sphere on a half-space: R* = R, m* = m,
    // with 1/E* = (1−ν²)/E for a rigid wall and twice that for a POM wall.
    let (e, nu, rho, r, v) = (2.9e9f64, 0.35f64, 1410.0f64, 0.0015f64, 1.0f64);
    let m = rho * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let f_max = |e_star: f64| {
        let d = (15.0 * m * v * v / (16.0 * e_star * r.sqrt())).powf(0.4);
        4.0 / 3.0 * e_star * r.sqrt() * d.powf(1.5)
    };
    let rigid = f_max(e / (1.0 - nu * nu));
    let pom = f_max(e / (2.0 * (1.0 - nu * nu)));
    let got_rigid = peak_force(dir.path(), "rigid");
    let got_pom = peak_force(dir.path(), "pom");
    // 0.5 %: the step is 0.05 × Rayleigh (~80 steps per contact).
    assert!(
        ((got_rigid - rigid) / rigid).abs() < 5e-3,
        "rigid wall: {got_rigid} N vs {rigid} N"
    );
    assert!(
        ((got_pom - pom) / pom).abs() < 5e-3,
        "POM wall: {got_pom} N vs {pom} N"
    );
}
