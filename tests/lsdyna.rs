//! `jamdem lsdyna` (issue 17 §6): the MAT_124 card and its curves against jcp.rs at the
//! same points, the fixed-width layout of every card line, a third-party reader
//! (ansys-dyna-core's keyword deck, tests/py/read_keyword.py) reading back every field
//! and curve point, the fit.toml input with one branch, and the errors for bad input.
//!
//! Precision: curve points are written with 14 significant digits (13 if negative), so
//! they agree with jcp.rs to 1e-12 relative; the material card's 10-character fields
//! hold 4 significant digits, and the curves are made with E as written.

mod common;
use common::{jamdem_output as jamdem, root};

use jamdem::calibration::jcp::{Branch, Constants, Table1};
use jamdem::calibration::lsdyna::{default_rates, STRAINS};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// Write the card of `input` at `p` MPa to `out` (plus `extra` arguments); panics with
/// stderr on failure.
fn write_card(input: &str, p: &str, out: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "lsdyna",
        input,
        "--vacuum",
        p,
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = jamdem(&args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::read_to_string(out).unwrap()
}

/// One keyword of the file: its name, the title line of a `_TITLE` keyword, and its
/// card lines (comment lines left out).
#[derive(Debug)]
struct Kw {
    name: String,
    title: Option<String>,
    cards: Vec<String>,
}

/// The file's keywords, read by this test on its own (not by the code under test).
fn keywords(text: &str) -> Vec<Kw> {
    let mut out: Vec<Kw> = Vec::new();
    for line in text.lines() {
        if line.starts_with('$') {
            continue;
        }
        if let Some(name) = line.strip_prefix('*') {
            out.push(Kw {
                name: name.to_string(),
                title: None,
                cards: vec![],
            });
            continue;
        }
        let kw = out.last_mut().expect("a card line before any keyword");
        if kw.name.ends_with("_TITLE") && kw.title.is_none() {
            kw.title = Some(line.to_string());
        } else {
            kw.cards.push(line.to_string());
        }
    }
    out
}

/// A card line cut into fields of `width`, each checked: the line is a whole number of
/// fields, each right-aligned with a blank first column and nothing after its value.
fn fields(line: &str, width: usize, n: usize) -> Vec<String> {
    assert!(line.is_ascii(), "{line:?}");
    assert_eq!(line.len(), width * n, "{n} fields of {width}: {line:?}");
    (0..n)
        .map(|k| {
            let f = &line[k * width..(k + 1) * width];
            assert!(f.starts_with(' '), "field {k} of {line:?} fills its column");
            assert!(
                !f.ends_with(' '),
                "field {k} of {line:?} is not right-aligned"
            );
            assert!(!f.trim().contains(' '), "field {k} of {line:?}: {f:?}");
            f.trim().to_string()
        })
        .collect()
}

fn real(f: &str) -> f64 {
    f.parse()
        .unwrap_or_else(|e| panic!("{f:?} is not a real: {e}"))
}

fn int(f: &str) -> i64 {
    f.parse()
        .unwrap_or_else(|e| panic!("{f:?} is not an integer: {e}"))
}

/// A curve as this test reads it: title, header reals (SFA, SFO, OFFA, OFFO at 1–4),
/// points.
type CurveRead = (String, [f64; 7], Vec<(f64, f64)>);

/// The card as this test reads it: material fields by name, curves by LCID.
#[derive(Debug)]
struct Card {
    mat: BTreeMap<&'static str, f64>,
    curves: BTreeMap<i64, CurveRead>,
}

const MAT_CARDS: [&[&str]; 4] = [
    &["mid", "ro", "e", "pr", "c", "p", "fail", "tdel"],
    &[
        "lcidc", "lcidt", "lcsrc", "lcsrt", "srflag", "lcfail", "ec", "rpct",
    ],
    &["pc", "pt", "pcutc", "pcutt", "pcutf"],
    &["k"],
];
const INTS: [&str; 6] = ["mid", "lcidc", "lcidt", "lcsrc", "lcsrt", "lcfail"];

fn read_card(text: &str) -> Card {
    assert!(text.starts_with("*KEYWORD\n"), "{}", &text[..40]);
    assert!(text.ends_with("*END\n"));
    for line in text.lines() {
        assert!(line.len() <= 80, "longer than 80 columns: {line:?}");
    }
    let kws = keywords(text);
    let names: Vec<&str> = kws.iter().map(|k| k.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "KEYWORD",
            "MAT_PLASTICITY_COMPRESSION_TENSION",
            "DEFINE_CURVE_TITLE",
            "DEFINE_CURVE_TITLE",
            "DEFINE_CURVE_TITLE",
            "DEFINE_CURVE_TITLE",
            "END"
        ]
    );
    let m = &kws[1];
    assert_eq!(m.cards.len(), MAT_CARDS.len(), "{:?}", m.cards);
    let mut mat = BTreeMap::new();
    for (line, names) in m.cards.iter().zip(MAT_CARDS) {
        for (f, name) in fields(line, 10, names.len()).iter().zip(names) {
            let v = if INTS.contains(name) {
                int(f) as f64
            } else {
                assert!(f.contains('.'), "{name} = {f:?} is written as a real");
                real(f)
            };
            mat.insert(*name, v);
        }
    }
    let mut curves = BTreeMap::new();
    for c in &kws[2..6] {
        let title = c.title.clone().expect("a title line");
        assert!(title.len() <= 80 && !title.contains(','), "{title:?}");
        let head = fields(&c.cards[0], 10, 8);
        let lcid = int(&head[0]);
        assert_eq!(int(&head[1]), 0, "SIDR");
        assert_eq!(int(&head[6]), 0, "DATTYP");
        assert_eq!(int(&head[7]), 0, "LCINT");
        let h = [
            0.0,
            real(&head[2]),
            real(&head[3]),
            real(&head[4]),
            real(&head[5]),
            0.0,
            0.0,
        ];
        let pts: Vec<(f64, f64)> = c.cards[1..]
            .iter()
            .map(|l| {
                let f = fields(l, 20, 2);
                (real(&f[0]), real(&f[1]))
            })
            .collect();
        curves.insert(lcid, (title, h, pts));
    }
    Card { mat, curves }
}

fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / b.abs()
    }
}

/// Every point of the card against jcp.rs at `p`, for constants `m` of each branch.
fn check_against_jcp(card: &Card, comp: &Constants, tens: &Constants, p: f64, rates: &[f64]) {
    let e = card.mat["e"];
    let base = 1000 * card.mat["mid"] as i64;
    for (lcid, c, b) in [
        (base + 1, comp, Branch::Compression),
        (base + 2, tens, Branch::Tension),
    ] {
        let (title, head, pts) = &card.curves[&lcid];
        assert!(title.contains(b.name()), "{title}");
        assert_eq!(head[1..5], [1.0, 1.0, 0.0, 0.0], "SFA SFO OFFA OFFO");
        let sigma = |x: f64| c.sigma(x, 1.0, p, 1.0).unwrap();
        // First point: plastic strain 0, on the elastic line and on the curve.
        let (a0, s0) = pts[0];
        assert_eq!(a0, 0.0, "{b}");
        assert!(s0 > c.alpha + c.beta * p, "{b}: {s0}");
        assert!(
            rel(sigma(s0 / e), s0) < 1e-12,
            "{b}: {} vs {s0}",
            sigma(s0 / e)
        );
        // The rest: at the default total strains above the first yield, in order.
        let strains: Vec<f64> = STRAINS.iter().copied().filter(|&x| x > s0 / e).collect();
        assert_eq!(pts.len(), strains.len() + 1, "{b}");
        for (&x, &(a, s)) in strains.iter().zip(&pts[1..]) {
            let sj = sigma(x);
            assert!(rel(s, sj) < 1e-12, "{b} at eps {x}: {s} vs {sj}");
            let ep = x - sj / e;
            assert!(rel(a, ep) < 1e-12, "{b} at eps {x}: eps_p {a} vs {ep}");
        }
    }
    for (lcid, c, b) in [
        (base + 3, comp, Branch::Compression),
        (base + 4, tens, Branch::Tension),
    ] {
        let (title, _, pts) = &card.curves[&lcid];
        assert!(title.contains(b.name()), "{title}");
        assert_eq!(pts.len(), rates.len() + 1);
        assert_eq!(pts[0].0, 0.0);
        let factor =
            |r: f64| c.sigma(0.03, r, p, 1.0).unwrap() / c.sigma(0.03, 1.0, p, 1.0).unwrap();
        assert!(rel(pts[0].1, factor(rates[0])) < 1e-12, "{b} at rate 0");
        for (&r, &(a, f)) in rates.iter().zip(&pts[1..]) {
            assert!(rel(a, r) < 1e-12, "{b}: rate {a} vs {r}");
            assert!(
                rel(f, factor(r)) < 1e-12,
                "{b} at {r}: {f} vs {}",
                factor(r)
            );
        }
    }
}

#[test]
fn the_table1_card_follows_jcp_at_every_point_and_every_field_sits_in_its_columns() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mat124.k");
    let text = write_card("calibration/table1.toml", "0.05", &out, &[]);
    let card = read_card(&text);
    let t = Table1::shipped();
    let p = 0.05;
    // The material card.
    let m = &card.mat;
    assert_eq!(m["mid"], 1.0);
    assert_eq!(m["ro"], 8.037e-10, "0.57 x 1410 kg/m^3 in t/mm^3");
    let e = t.compression.sigma(0.001, 1.0, p, 1.0).unwrap() / 0.001;
    assert!(rel(m["e"], e) < 5e-4, "{} vs {e}", m["e"]);
    assert_eq!(m["pr"], 0.3);
    for k in [
        "c", "p", "fail", "tdel", "srflag", "ec", "rpct", "pcutc", "pcutt", "pcutf", "k",
    ] {
        assert_eq!(m[k], 0.0, "{k}");
    }
    assert_eq!(
        [m["lcidc"], m["lcidt"], m["lcsrc"], m["lcsrt"], m["lcfail"]],
        [1001.0, 1002.0, 1003.0, 1004.0, 0.0]
    );
    let first = |id| card.curves[&id].2[0].1;
    assert!(rel(m["pc"], first(1001) / 3.0) < 5e-4);
    assert!(rel(m["pt"], first(1002) / 3.0) < 5e-4);
    // The header says what the card is made of.
    for needle in [
        "Source: calibration/table1.toml",
        "Vacuum p = 0.05 MPa",
        "eps0_dot = 1 /s",
        "engineering_total",
        "Units: mm, s, tonne, N, MPa",
        "eps_p = eps - sigma(eps)/E",
        "RO = 803.7 kg/m^3",
        "PR = 0.3",
    ] {
        assert!(text.contains(needle), "no {needle:?} in the header");
    }
    check_against_jcp(&card, &t.compression, &t.tension, p, &default_rates(1.0));
}

#[test]
fn the_shipped_example_is_what_the_command_writes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mat124.k");
    let shipped = root().join("calibration/mat124_table1_p0.05.k");
    let text = write_card("calibration/table1.toml", "0.05", &out, &[]);
    let want = std::fs::read_to_string(&shipped).unwrap();
    // The command line in the header names the output; the rest is the same.
    let strip = |t: &str| -> String {
        let mut lines = Vec::new();
        let mut skip = false;
        for l in t.lines() {
            if l.starts_with("$ Command:") {
                skip = true;
                continue;
            }
            if skip && l.starts_with("$   ") {
                continue;
            }
            skip = false;
            lines.push(l.to_string());
        }
        lines.join("\n")
    };
    assert_eq!(
        strip(&text),
        strip(&want),
        "calibration/mat124_table1_p0.05.k is stale: regenerate it with `jamdem lsdyna calibration/table1.toml --vacuum 0.05 --out calibration/mat124_table1_p0.05.k`"
    );
}

#[test]
fn given_rates_strains_and_properties_land_on_the_card() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.k");
    let text = write_card(
        "calibration/table1.toml",
        "0.03",
        &out,
        &[
            "--rates",
            "100,0.01,1",
            "--strains",
            "0.05,0.01,0.1",
            "--young",
            "200",
            "--poisson",
            "0.25",
            "--density",
            "1000",
            "--mid",
            "7",
            "--pc",
            "0.02",
            "--pt",
            "0.004",
        ],
    );
    let card = read_card(&text);
    let m = &card.mat;
    assert_eq!(
        [m["mid"], m["e"], m["pr"], m["ro"], m["pc"], m["pt"]],
        [7.0, 200.0, 0.25, 1e-9, 0.02, 0.004]
    );
    let t = Table1::shipped();
    let p = 0.03;
    assert_eq!(
        [m["lcidc"], m["lcidt"], m["lcsrc"], m["lcsrt"]],
        [7001.0, 7002.0, 7003.0, 7004.0]
    );
    for (id, c) in [(7001, &t.compression), (7002, &t.tension)] {
        let pts = &card.curves[&id].2;
        assert_eq!(pts.len(), 4, "first yield then 0.01, 0.05, 0.1");
        for (&x, &(a, s)) in [0.01, 0.05, 0.1].iter().zip(&pts[1..]) {
            let sj = c.sigma(x, 1.0, p, 1.0).unwrap();
            assert!(rel(s, sj) < 1e-12 && rel(a, x - sj / 200.0) < 1e-12);
        }
    }
    let rates: [f64; 3] = [0.01, 1.0, 100.0];
    for (id, c) in [(7003, &t.compression), (7004, &t.tension)] {
        let pts = &card.curves[&id].2;
        let a: Vec<f64> = pts.iter().map(|q| q.0).collect();
        assert_eq!(a, [0.0, 0.01, 1.0, 100.0]);
        for (&r, &(_, f)) in rates.iter().zip(&pts[1..]) {
            let want = 1.0 + (c.xi - c.mu * p) * r.ln();
            assert!(rel(f, want) < 1e-12, "{f} vs {want}");
        }
    }
}

/// ansys-dyna-core's deck (tests/py/read_keyword.py) on the card: every field and point
/// it reads equals this test's own reading of the columns, bit for bit (both parse the
/// same decimal strings).
#[test]
fn ansys_dyna_core_reads_back_every_field_and_curve_point() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mat124.k");
    let text = write_card("calibration/table1.toml", "0.07", &out, &["--mid", "3"]);
    let o = Command::new("python3")
        .arg(root().join("tests/py/read_keyword.py"))
        .arg(&out)
        .output();
    let o = match o {
        Ok(o) if o.status.code() != Some(2) => o,
        Ok(o) => panic!(
            "the keyword reader ansys-dyna-core is missing: run `bash scripts/test.sh` (it installs it): {}",
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) => panic!("python3 is needed for this test: run `bash scripts/test.sh` ({e})"),
    };
    assert!(
        o.status.success(),
        "read_keyword.py failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let got: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(got["unparsed"].as_array().unwrap().len(), 0, "{got}");
    assert_eq!(
        got["keywords"],
        serde_json::json!([
            "MatPlasticityCompressionTension",
            "DefineCurve",
            "DefineCurve",
            "DefineCurve",
            "DefineCurve"
        ])
    );
    let card = read_card(&text);
    let mat = &got["mat"][0];
    for (name, &v) in &card.mat {
        let r = mat[name].as_f64().unwrap();
        assert_eq!(r, v, "{name}: the reader got {}", mat[name]);
    }
    assert_eq!(mat["lcidc"], 3001);
    assert_eq!(mat["mid"], 3);
    assert_eq!(mat["viscoelastic_rows"], 0);
    assert!(mat["srfilt"].is_null(), "SRFILT left blank");
    let curves = got["curves"].as_array().unwrap();
    assert_eq!(curves.len(), 4);
    for c in curves {
        let lcid = c["lcid"].as_i64().unwrap();
        let (title, head, pts) = &card.curves[&lcid];
        assert_eq!(c["title"].as_str().unwrap(), title);
        assert_eq!(c["sidr"], 0);
        assert_eq!(c["dattyp"], 0);
        assert_eq!(c["lcint"], 0);
        for (k, name) in [(1, "sfa"), (2, "sfo"), (3, "offa"), (4, "offo")] {
            assert_eq!(c[name].as_f64().unwrap(), head[k], "{lcid} {name}");
        }
        let rp = c["points"].as_array().unwrap();
        assert_eq!(rp.len(), pts.len(), "{lcid}");
        for (q, &(a, o)) in rp.iter().zip(pts) {
            assert_eq!(q[0].as_f64().unwrap(), a, "{lcid}");
            assert_eq!(q[1].as_f64().unwrap(), o, "{lcid}");
        }
    }
    let t = Table1::shipped();
    check_against_jcp(&card, &t.compression, &t.tension, 0.07, &default_rates(1.0));
}

fn fails_with(args: &[&str], needles: &[&str]) {
    let o = jamdem(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} succeeded");
    for n in needles {
        assert!(err.contains(n), "{args:?}: no `{n}` in: {err}");
    }
}

/// Curves of one branch from Table 1 at two vacuums and two rates, as `jamdem fit`'s CSV
/// (signed, compression positive).
fn compression_csv(path: &Path) {
    let c = Table1::shipped().compression;
    let mut s = String::from("strain,stress_pa,vacuum_pa,rate\n");
    for p in [3e4, 7e4] {
        for r in [0.1, 10.0] {
            for i in 1..=20 {
                let e = 0.005 * i as f64;
                s.push_str(&format!(
                    "{e:e},{:e},{p:e},{r:e}\n",
                    c.sigma_pa(e, r, p, 1.0).unwrap()
                ));
            }
        }
    }
    std::fs::write(path, s).unwrap();
}

#[test]
fn a_one_branch_fit_is_refused_unless_the_other_comes_from_table1() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("c.csv");
    compression_csv(&csv);
    let rep = dir.path().join("fit");
    let o = jamdem(&["fit", csv.to_str().unwrap(), "--out", rep.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fit = rep.join("fit.toml");
    let fit_s = fit.to_str().unwrap();
    let out = dir.path().join("m.k");
    let out_s = out.to_str().unwrap();
    fails_with(
        &["lsdyna", fit_s, "--vacuum", "0.05", "--out", out_s],
        &[
            fit_s,
            "`tension` missing",
            "compression branch only",
            "--other-branch table1",
        ],
    );
    let text = write_card(fit_s, "0.05", &out, &["--other-branch", "table1"]);
    assert!(
        text.contains("tension branch was missing: taken from Table 1"),
        "{text}"
    );
    let card = read_card(&text);
    // The fit of exact Table 1 curves gives Table 1's compression; tension is Table 1's.
    let v: toml::Value = std::fs::read_to_string(&fit).unwrap().parse().unwrap();
    let mut a = [0.0; 8];
    for c in v["compression"]["constants"].as_array().unwrap() {
        let k = Constants::index(c["name"].as_str().unwrap()).unwrap();
        a[k] = c["value"].as_float().unwrap();
    }
    let t = Table1::shipped();
    check_against_jcp(
        &card,
        &Constants::from_array(a),
        &t.tension,
        0.05,
        &default_rates(1.0),
    );
}

#[test]
fn bad_input_is_refused_with_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.k");
    let o = out.to_str().unwrap();
    let t1 = "calibration/table1.toml";
    fails_with(
        &["lsdyna", t1, "--vacuum", "0.2", "--out", o],
        &["--vacuum 0.2", "0 to 0.1 MPa"],
    );
    fails_with(
        &["lsdyna", t1, "--vacuum", "-0.01", "--out", o],
        &["--vacuum -0.01"],
    );
    fails_with(
        &[
            "lsdyna", t1, "--vacuum", "0.05", "--rates", "1,0", "--out", o,
        ],
        &["--rates", "rate 0 /s", "> 0"],
    );
    fails_with(
        &[
            "lsdyna", t1, "--vacuum", "0.05", "--rates", "1,-3", "--out", o,
        ],
        &["--rates", "rate -3 /s"],
    );
    fails_with(
        &["lsdyna", "no/such.toml", "--vacuum", "0.05", "--out", o],
        &["cannot read no/such.toml"],
    );
    let bad = dir.path().join("bad.toml");
    let text = std::fs::read_to_string(root().join(t1)).unwrap();
    std::fs::write(&bad, text.replace("psi = 2.28", "psy = 2.28")).unwrap();
    fails_with(
        &[
            "lsdyna",
            bad.to_str().unwrap(),
            "--vacuum",
            "0.05",
            "--out",
            o,
        ],
        &[bad.to_str().unwrap(), "psy"],
    );
    std::fs::write(&bad, text.replace("chi = 1.25", "chi = 20.0")).unwrap();
    fails_with(
        &[
            "lsdyna",
            bad.to_str().unwrap(),
            "--vacuum",
            "0.05",
            "--out",
            o,
        ],
        &["compression", "exponent upsilon - chi p", "not positive"],
    );
    std::fs::write(&bad, "[settings]\nrate_ref_per_s = 1.0\nstrain = \"engineering_total\"\n[compression]\nconstants = [{ name = \"alpha\", value = 0.1 }]\n").unwrap();
    fails_with(
        &[
            "lsdyna",
            bad.to_str().unwrap(),
            "--vacuum",
            "0.05",
            "--out",
            o,
        ],
        &[bad.to_str().unwrap(), "compression.constants", "\"beta\""],
    );
    fails_with(
        &[
            "lsdyna",
            t1,
            "--vacuum",
            "0.05",
            "--out",
            "/nonexistent-dir/m.k",
        ],
        &["cannot write /nonexistent-dir/m.k"],
    );
    assert!(!out.exists(), "nothing written on an error");
}
