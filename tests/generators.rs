//! Particle generators: random fills are non-overlapping, inside their region, within
//! their radius range and reproducible from the seed; lattices have the stated spacing.

mod common;

use jamdem::scene::Scene;
use jamdem::Vec3;
use std::path::Path;

fn scene(particles: &str) -> Scene {
    let text = common::minimal_scene_with(particles);
    Scene::from_str(&text, Path::new("gen.toml"), &[]).unwrap_or_else(|e| panic!("{e}"))
}

fn spheres(s: &Scene) -> Vec<(Vec3, f64)> {
    let p = s.particles().unwrap();
    (0..p.len()).map(|i| (p.pos[i], p.radius[i])).collect()
}

fn assert_no_overlap(sp: &[(Vec3, f64)]) {
    for a in 0..sp.len() {
        for b in a + 1..sp.len() {
            let d = (sp[a].0 - sp[b].0).norm();
            assert!(
                d >= sp[a].1 + sp[b].1,
                "spheres {a} and {b} overlap: gap {}",
                d - sp[a].1 - sp[b].1
            );
        }
    }
}

const CYL: &str = r#"
[[particles]]
kind = "random_cylinder"
material = "pom"
count = 600
base = [0.0, 0.0, 0.0]
cylinder_radius = 0.0255
length = 0.05
radius = { min = 0.00142, max = 0.00158 }
seed = 7
"#;

#[test]
fn random_cylinder_fill_is_inside_disjoint_and_within_the_radius_range() {
    let sp = spheres(&scene(CYL));
    assert_eq!(sp.len(), 600);
    for (k, (x, r)) in sp.iter().enumerate() {
        assert!((0.00142..=0.00158).contains(r), "sphere {k}: radius {r}");
        let radial = (x.x * x.x + x.y * x.y).sqrt();
        assert!(
            radial + r <= 0.0255 + 1e-15,
            "sphere {k} pokes out radially"
        );
        assert!(
            x.z >= *r && x.z <= 0.05 - r,
            "sphere {k} pokes out of an end"
        );
    }
    assert_no_overlap(&sp);
    // The radii fill the range: uniform in [min, max] gives a mean near the middle
    // (600 samples: standard error 0.08/√12/√600 mm ≈ 0.001 mm; allow 5 of them).
    let mean = sp.iter().map(|s| s.1).sum::<f64>() / sp.len() as f64;
    assert!((mean - 0.0015).abs() < 5e-6, "mean radius {mean}");
}

#[test]
fn random_fill_is_reproducible_from_its_seed() {
    let a = spheres(&scene(CYL));
    let b = spheres(&scene(CYL));
    assert_eq!(a, b, "same seed, different packing");
    let c = spheres(&scene(&CYL.replace("seed = 7", "seed = 8")));
    assert_ne!(a, c, "another seed gave the same packing");
}

#[test]
fn random_box_fill_is_inside_and_disjoint() {
    let sp = spheres(&scene(
        r#"
[[particles]]
kind = "random_box"
material = "pom"
count = 400
min = [0.0, 0.0, 0.0]
max = [0.03, 0.03, 0.03]
radius = 0.0015
"#,
    ));
    assert_eq!(sp.len(), 400);
    for (x, r) in &sp {
        for q in 0..3 {
            assert!(x[q] >= *r && x[q] <= 0.03 - r, "{x:?} pokes out");
        }
    }
    assert_no_overlap(&sp);
}

#[test]
fn lattice_has_the_stated_count_and_spacing() {
    let sp = spheres(&scene(
        r#"
[[particles]]
kind = "lattice"
material = "pom"
origin = [0.001, 0.002, 0.003]
spacing = [0.0031, 0.0032, 0.0033]
count = [4, 3, 2]
radius = 0.0015
"#,
    ));
    assert_eq!(sp.len(), 24);
    // Scene order: x fastest, then y, then z.
    let last = sp[23].0;
    let want = Vec3::new(0.001 + 3.0 * 0.0031, 0.002 + 2.0 * 0.0032, 0.003 + 0.0033);
    assert!((last - want).norm() < 1e-15, "{last:?} vs {want:?}");
    assert!((sp[1].0 - sp[0].0 - Vec3::new(0.0031, 0.0, 0.0)).norm() < 1e-15);
}

#[test]
fn a_fill_too_dense_for_random_insertion_is_refused_with_the_key() {
    let text = CYL.replace("count = 600", "count = 20000");
    let err = Scene::from_str(
        &common::minimal_scene_with(&text),
        Path::new("dense.toml"),
        &[],
    )
    .unwrap()
    .particles()
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("dense.toml: key `particles.0.count` = 20000"),
        "{err}"
    );
    assert!(err.contains("spheres fit"), "{err}");
}

/// The memory estimate counts what the build makes, without making it: the 8k bench's
/// particle file row by row, `vpp_small`'s fill (by packing) and sleeve node for node.
#[test]
fn the_estimate_counts_the_particles_the_build_makes() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let bench = Scene::load(&root.join("scenes/bench_settle8k.toml"), &[]).unwrap();
    let est = bench.estimate().unwrap();
    assert_eq!((est.grains, est.nodes), (8000.0, 0.0));
    assert_eq!(bench.particles().unwrap().len(), 8000);
    let vpp = Scene::load(&root.join("scenes/vpp_small.toml"), &[]).unwrap();
    let est = vpp.estimate().unwrap();
    let (sim, _) = vpp.build().unwrap_or_else(|e| panic!("{e}"));
    let nodes: usize = sim.model.membranes.iter().map(|m| m.slots.len()).sum();
    assert_eq!(est.nodes, nodes as f64);
    assert_eq!(est.grains + est.nodes, sim.particles.len() as f64);
    // The figures the estimate gives these scenes (module doc of scene/estimate.rs).
    for (e, lo, hi) in [(bench.estimate().unwrap(), 15.0, 30.0), (est, 10.0, 25.0)] {
        let mib = e.bytes / (1024.0 * 1024.0);
        assert!((lo..hi).contains(&mib), "{mib} MiB: {e:?}");
    }
}

/// Where a membrane's spacing defaults to the smallest grain radius, the estimate takes
/// the smallest radius the fill may draw: at least the nodes the build makes.
#[test]
fn the_estimate_of_a_default_spacing_bounds_the_build() {
    let text = common::minimal_scene_with(
        r#"[[particles]]
kind = "random_cylinder"
material = "pom"
count = 30
base = [0.0, 0.0, 0.0]
cylinder_radius = 0.01
length = 0.03
radius = { min = 0.0014, max = 0.0016 }
"#,
    )
    .replace("[[stages]]", "[[materials]]\nname = \"pe\"\nyoung = 1e7\npoisson = 0.45\ndensity = 950.0\n\n[[membranes]]\nname = \"sleeve\"\nbase = [0.0, 0.0, 0.0]\nradius = 0.0115\nlength = 0.03\nthickness = 1.5e-4\nyoung = 1e7\ndensity = 950.0\nmaterial = \"pe\"\n\n[[stages]]");
    let s = Scene::from_str(&text, Path::new("gen.toml"), &[]).unwrap_or_else(|e| panic!("{e}"));
    let est = s.estimate().unwrap();
    let (sim, _) = s.build().unwrap_or_else(|e| panic!("{e}"));
    let nodes = sim.model.membranes[0].slots.len() as f64;
    assert!(
        est.grains == 30.0 && est.nodes >= nodes && est.nodes < 1.2 * nodes,
        "{est:?}: {nodes} nodes built"
    );
}
