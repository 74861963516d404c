//! The absorber experiment (`src/experiments/absorber.rs`) on a shortened
//! `scenes/absorber_small.toml`: the actuator pushes the arm 2 mm and back at 50 mm/s,
//! then the vacuum is released. What must hold: `absorber.csv` and `absorber.json` name
//! every column; the energy column is `∫ P dδ` of the force and displacement columns; the
//! core absorbs energy over the cycle (a positive loop area, below the loading leg's
//! work); the device keeps a tilt once the actuator is back (the granulate under vacuum
//! deforms plastically, Fig. 5's point 3); the pusher never pulls; `summary.json` carries
//! the same figures; no grain leaves the sleeve; the device's energy ledger closes over
//! the cycle; a halt mid-excitation and a resume on another thread count give the same
//! files bit for bit.

mod common;
use common::{read_bytes, temp_dir};
use jamdem::run::{run, RunConfig};

fn column(header: &str, name: &str) -> usize {
    header
        .split(',')
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name} in {header}"))
}

#[test]
fn a_short_cycle_of_the_small_absorber_absorbs_energy_and_leaves_a_tilt() {
    let dir = temp_dir("absorber");
    let out = dir.path().join("run");
    let sets = [
        // 2 mm and back at 50 mm/s (40 ms each way), a short release and return.
        "stages.excite.bodies.ram.stroke=[0.002, 0.0, 0.0]",
        "stages.release.duration=0.004",
        "stages.release.membranes.sleeve.ramp=0.003",
        "stages.return.duration=0.002",
        // A row every 20 steps, so the rows' trapezoids check the step-wise energy
        // column closely (below).
        "output.series_every=20",
    ];
    let config = |out: &std::path::Path, halt: Option<u64>| RunConfig {
        scene: common::scene_path("scenes/absorber_small.toml"),
        out: Some(out.to_path_buf()),
        threads: Some(2),
        overrides: sets.iter().map(|s| s.to_string()).collect(),
        halt_at_step: halt,
        ..Default::default()
    };
    run(&config(&out, None)).unwrap_or_else(|e| panic!("{e}"));
    let text = String::from_utf8(read_bytes(out.join("absorber.csv"))).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .enumerate()
                .map(|(k, v)| if k == 1 { 0.0 } else { v.parse().unwrap() })
                .collect()
        })
        .collect();
    let (cd, cf, ce, ct, cl) = (
        column(header, "displacement_m"),
        column(header, "force_n"),
        column(header, "energy_j"),
        column(header, "tilt_rad"),
        column(header, "loading"),
    );
    let loading: Vec<&Vec<f64>> = rows.iter().filter(|r| r[cl] == 1.0).collect();
    assert!(loading.len() > 50, "only {} loading rows", loading.len());
    // The energy column is ∫ P dδ summed every step (the pusher's force times the ram's
    // displacement); the trapezoids of the rows' force and displacement columns sample
    // the same curve: within 1 % (0.32 % measured with a row every 20 steps, 2.9 % every
    // 200: the head chatters a little between rows).
    let mut e = 0.0;
    for w in loading.windows(2) {
        e += 0.5 * (w[0][cf] + w[1][cf]) * (w[1][cd] - w[0][cd]);
    }
    let last = loading.last().unwrap();
    assert!(
        (last[ce] - e).abs() <= 0.01 * e.abs(),
        "energy column {} against the rows' trapezoids {e}",
        last[ce]
    );
    let e = last[ce];
    // The loading leg's work, and the loop: positive, and below the leg's work.
    let top = loading
        .iter()
        .enumerate()
        .max_by(|a, b| a.1[cd].total_cmp(&b.1[cd]))
        .unwrap()
        .0;
    let leg = loading[top][ce];
    assert!(
        (loading[top][cd] - 0.002).abs() < 1e-4,
        "the actuator reached {} m",
        loading[top][cd]
    );
    assert!(leg > 0.0 && e > 0.0, "loading work {leg} J, absorbed {e} J");
    assert!(
        e < leg,
        "absorbed {e} J is more than the loading work {leg} J"
    );
    // The pusher never pulls.
    assert!(rows.iter().all(|r| r[cf] >= 0.0));
    // Back at the start the device stays tilted: at least a tenth of the largest tilt.
    let most = loading.iter().map(|r| r[ct]).fold(0.0, f64::max);
    assert!(
        last[ct] > 0.1 * most,
        "tilt {} at the end of the cycle, {most} at most",
        last[ct]
    );
    // absorber.json names every column and gives the run's figures.
    let meta: serde_json::Value =
        serde_json::from_slice(&read_bytes(out.join("absorber.json"))).unwrap();
    let names: Vec<&str> = meta["columns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(names.join(","), header);
    assert_eq!(meta["absorbed_energy_j"].as_f64().unwrap(), last[ce]);
    let peak = loading.iter().map(|r| r[cf]).fold(0.0, f64::max);
    assert_eq!(meta["peak_force_n"].as_f64().unwrap(), peak);
    // The outward peak: the largest force up to the row of the largest displacement.
    let outward = loading[..=top].iter().map(|r| r[cf]).fold(0.0, f64::max);
    assert_eq!(meta["outward_peak_force_n"].as_f64().unwrap(), outward);
    // The same figures in summary.json; no grain left the sleeve.
    let summary: serde_json::Value =
        serde_json::from_slice(&read_bytes(out.join("summary.json"))).unwrap();
    let fig = &summary["experiment"];
    assert_eq!(fig["peak_force_n"], meta["peak_force_n"]);
    assert_eq!(fig["absorbed_energy_j"], meta["absorbed_energy_j"]);
    assert_eq!(fig["grains_outside_sleeve"].as_u64(), Some(0));
    // The device's ledger over the cycle: the actuator's, the vacuum's and the contact
    // springs' stiffness work against what the sample, the bodies, the springs and the
    // pushers hold more and lost. The vacuum's work is 3.5 times the actuator's here, so
    // a term left out (the sealed ends', the bodies') would show as a residual of that
    // order. Measured −4.9 % of the actuator's work on this cycle since the stiffness
    // work is counted (−2.7 % before, when the granular side's error cancelled part of
    // the coupling's; what is left is the coupling's step error, README "The absorber").
    // Bound: 5 %, unchanged.
    let ledger = &fig["ledger_over_loading"];
    let share = ledger["residual_share_of_actuator_work"].as_f64().unwrap();
    assert!(
        share.abs() < 0.05,
        "the device's ledger leaves {share} of the actuator's work: {ledger}"
    );
    assert!(
        (ledger["actuator_work_j"].as_f64().unwrap() - e).abs() <= 1e-12 * e,
        "the ledger's actuator work is not the energy column"
    );

    // Halted mid-excitation (the ram on its way out, the plate loaded by grains, rings
    // and vacuum) and resumed on one thread: the same absorber.csv and series.csv, bit
    // for bit.
    let cs = column(header, "step");
    let mid = loading[loading.len() / 3][cs] as u64 + 37;
    let halted = dir.path().join("halted");
    let h = run(&config(&halted, Some(mid))).unwrap_or_else(|e| panic!("{e}"));
    assert!(h.halted, "the run did not halt at step {mid}");
    run(&RunConfig {
        resume: Some(halted.clone()),
        threads: Some(1),
        ..Default::default()
    })
    .unwrap_or_else(|e| panic!("{e}"));
    for file in ["absorber.csv", "series.csv"] {
        let (a, b) = (read_bytes(out.join(file)), read_bytes(halted.join(file)));
        assert!(
            a == b,
            "{file} after a halt at step {mid} and a resume differs at {}",
            common::first_difference(&b, &a)
        );
    }
}
