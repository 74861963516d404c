//! Love–Weber stress of a compressed, settled packing in a box of frictionless rigid
//! walls (scenes/box_stress.toml) against the wall forces (docs/PHYSICS.md §3).

mod common;
use common::*;
use jamdem::run::{run, RunConfig};
use jamdem::Vec3;

#[test]
fn love_weber_equals_wall_force_over_area() {
    let dir = temp_dir("box-stress");
    let cfg = RunConfig {
        scene: scene_path("scenes/box_stress.toml"),
        out: Some(dir.path().to_path_buf()),
        threads: Some(2),
        ..Default::default()
    };
    let outcome = run(&cfg).unwrap_or_else(|e| panic!("{e}"));
    let sim = &outcome.sim;
    for s in &outcome.summary.stages {
        println!("stage {}: {} steps, {}", s.name, s.steps, s.end);
    }
    let w = |name: &str| sim.model.walls.iter().position(|w| w.name == name).unwrap();
    // Box: the inside of the six walls now (the top has moved by its offset).
    let (lx, ly) = (0.02, 0.02);
    let top_z = 0.035 + sim.model.walls[w("top")].offset.z;
    let lo = Vec3::zeros();
    let hi = Vec3::new(lx, ly, top_z);
    let loads = sim.wall_loads();
    let f_top = loads[w("top")].0.z; // the top is pushed up, +z
    let f_bottom = -loads[w("bottom")].0.z;
    let f_xhi = loads[w("xhi")].0.x;
    let s = sim.love_weber(lo, hi);
    let szz_wall = f_top / (lx * ly);
    let sxx_wall = f_xhi / (ly * top_z);
    let trace3 = (s[0][0] + s[1][1] + s[2][2]) / 3.0;
    println!(
        "top z {top_z:.5e} m, packing {:.4}, coordination {:.3}, unbalanced {:.3e}, KE {:.3e} J",
        sim.particles.solid_volume() / (lx * ly * top_z),
        sim.coordination(),
        sim.unbalanced_force(),
        sim.particles.kinetic_energy()
    );
    println!("walls: top {f_top:.5e} N, bottom {f_bottom:.5e} N, xhi {f_xhi:.5e} N");
    println!("Love–Weber σ [Pa]: {s:?}");
    println!(
        "σ_zz {:.6e} vs F_top/A {szz_wall:.6e} ({:+.3} %); σ_xx {:.6e} vs F_xhi/A {sxx_wall:.6e} ({:+.3} %)",
        s[2][2],
        100.0 * (s[2][2] / szz_wall - 1.0),
        s[0][0],
        100.0 * (s[0][0] / sxx_wall - 1.0)
    );
    // The packing must be jammed and loaded for the comparison to mean anything:
    // mean stress above 1 kPa, the hold stage ended on its threshold.
    assert!(
        szz_wall > 1e3,
        "top wall stress only {szz_wall} Pa: the packing did not jam"
    );
    assert!(
        outcome.summary.stages[1].end.starts_with("threshold met"),
        "hold stage: {}",
        outcome.summary.stages[1].end
    );
    assert!(
        rel(s[2][2], szz_wall) < 0.02,
        "σ_zz {} vs F_top/A {szz_wall}",
        s[2][2]
    );
    // Lateral: frictionless side walls give σ_xx = F_xhi/(L_y H) by the same identity.
    assert!(
        rel(s[0][0], sxx_wall) < 0.02,
        "σ_xx {} vs F_xhi/A {sxx_wall}",
        s[0][0]
    );
    // Equilibrium without gravity: bottom and top carry the same force (2 %).
    assert!(
        rel(f_bottom, f_top) < 0.02,
        "bottom {f_bottom} vs top {f_top}"
    );
    // The per-particle stress moments sum to the same tensor: −(1/V) Σ_p M_p over the
    // box's particles is its Love–Weber stress (the sub-volume stresses of the VPP
    // diagnostics are made of these moments), to round-off.
    let moments = sim.stress_moments();
    let p = &sim.particles;
    let mut sum = nalgebra::Matrix3::<f64>::zeros();
    for (i, m) in moments.iter().enumerate() {
        if (0..3).all(|k| p.pos[i][k] >= lo[k] && p.pos[i][k] <= hi[k]) {
            sum += m;
        }
    }
    let vol = lx * ly * top_z;
    for a in 0..3 {
        for b in 0..3 {
            let from_moments = -sum[(a, b)] / vol;
            assert!(
                (from_moments - s[a][b]).abs() < 1e-9 * trace3.abs(),
                "σ_{a}{b}: {from_moments:e} from the moments, {:e} from love_weber",
                s[a][b]
            );
        }
    }
    for (a, b) in [(0, 1), (0, 2), (1, 2)] {
        {
            let asym = (s[a][b] - s[b][a]).abs();
            assert!(
                asym < 1e-3 * trace3.abs(),
                "σ_{a}{b} − σ_{b}{a} = {asym:e}, trace/3 = {trace3:e}"
            );
        }
    }
}
