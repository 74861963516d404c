//! An STL mesh wall (through parry3d) acts like the plane it lies in, and a cylinder
//! wall holds spheres inside it: rebound of a sphere dropped on each.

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
    let steps = (1e-4 / sim.dt).round() as u64;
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
    let steps = (1e-4 / sim.dt).round() as u64;
    sim.step_many(steps).unwrap();
    let v = sim.particles.vel[0];
    assert!(v.x < -0.4 && v.x > -0.6, "rebound {v:?}");
    // The wall pushed radially: no tangential or axial velocity appears.
    assert!(v.y.abs() < 1e-9 && v.z.abs() < 1e-9, "{v:?}");
}
