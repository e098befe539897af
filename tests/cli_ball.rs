//! `eulerfsi ball` and `eulerfsi csm1` as their users meet them: tiny successful runs whose
//! record and time series carry the contract's keys, a Newton failure that keeps what was
//! written, and the validation errors (exit code 2, the option named, nothing written, no
//! panic). The runs use the coarsest meshes and two or three time steps (about a second each).

mod common;
use common::{assert_fails, read_json, run_in, stderr, stdout};
use serde_json::Value;

/// A bad input is refused with exit code 2 before anything is written.
fn assert_refused(args: &[&str], needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    assert_fails(&run_in(dir.path(), args), 2, needles);
    assert!(
        !dir.path().join("output").exists(),
        "{args:?} wrote output before refusing"
    );
}

/// Three steps of the ball on the h = 2^-3 mesh.
const TINY_BALL: [&str; 7] = [
    "ball",
    "--refinements",
    "3",
    "--dt",
    "0.01",
    "--t-end",
    "0.03",
];

#[test]
fn tiny_ball_run_writes_record_series_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_in(dir.path(), &TINY_BALL);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    let out = dir.path().join("output/ball");
    let rec = read_json(&out.join("record.json"));
    assert_eq!(rec["benchmark"], "ball");
    let p = &rec["parameters"];
    for k in [
        "rho-f",
        "viscosity",
        "rho-s",
        "mu-s",
        "lambda-s",
        "gravity",
        "dt",
        "t-end",
        "refinements",
        "adaptive",
        "cut-depth",
        "newton-tol",
        "newton-max-iter",
        "output",
        "threads",
    ] {
        assert!(!p[k].is_null(), "parameter {k} missing: {p}");
    }
    // The default deformation scale is recorded as the value used (μ_s / 0.4²).
    let s_d = p["deformation-scale"].as_f64().unwrap();
    assert!((s_d - 1e4 / 0.16).abs() < 1e-9 * s_d, "{s_d}");
    let cycles = rec["cycles"].as_array().unwrap();
    assert_eq!(cycles.len(), 1);
    let c = &cycles[0];
    assert_eq!(c["n_dofs"].as_u64(), Some(1445));
    assert!(c["n_cells"].as_u64().unwrap() > 0, "{c}");
    assert!(c["h_min"].as_f64().unwrap() > 0.0, "{c}");
    assert!(c["times"]["total"].is_number(), "{c}");
    assert!(
        (c["values"]["t"].as_f64().unwrap() - 0.03).abs() < 1e-9,
        "{c}"
    );

    let text = std::fs::read_to_string(out.join("series.jsonl")).unwrap();
    let rows: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), 4, "initial state and three steps");
    for row in &rows {
        for k in [
            "t",
            "mass",
            "volume",
            "vy_integral",
            "vy_mean",
            "wall_stress",
            "solid_stress",
            "gap",
        ] {
            assert!(row[k].as_f64().is_some_and(f64::is_finite), "{k}: {row}");
        }
    }
    // The ball starts falling.
    assert!(
        rows[3]["vy_integral"].as_f64().unwrap() < 0.0,
        "{}",
        rows[3]
    );
    for f in ["ball.pvd", "ball_00000.vtu", "falling_ball_gap.png"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let s = stdout(&o);
    assert!(s.contains("t_C") && s.contains("record.json"), "{s}");
}

#[test]
fn ball_newton_failure_keeps_the_series() {
    let dir = tempfile::tempdir().unwrap();
    let mut args = TINY_BALL.to_vec();
    args.extend(["--newton-max-iter", "1", "--max-halvings", "0"]);
    args.extend(["--geometry-iterations", "1", "--newton-tol", "1e-12"]);
    let o = run_in(dir.path(), &args);
    assert_fails(&o, 1, &["step 1", "series.jsonl"]);
    let out = dir.path().join("output/ball");
    let rec = read_json(&out.join("record.json"));
    assert_eq!(rec["parameters"]["newton-max-iter"], 1);
    assert!(out.join("series.jsonl").is_file());
}

#[test]
fn bad_ball_input_is_named_before_anything_runs() {
    assert_refused(
        &["ball", "--solid-det-min", "1.5"],
        &["solid-det-min", "(0, 1)"],
    );
    assert_refused(&["ball", "--solid-det-min", "0"], &["solid-det-min"]);
    assert_refused(
        &["ball", "--transfer-eval", "q3"],
        &["transfer-eval", "q2-velocity"],
    );
    assert_refused(&["ball", "--dt", "0"], &["dt"]);
    assert_refused(&["ball", "--dt", "-0.01"], &["dt"]);
    assert_refused(
        &["ball", "--dt", "0.1", "--t-end", "0.05"],
        &["dt", "t-end"],
    );
    assert_refused(&["ball", "--dt", "1e-300"], &["dt", "time steps"]);
    assert_refused(
        &["ball", "--dt", "1e-300", "--t-end", "1e-300"],
        &["dt", "1e-9"],
    );
    assert_refused(&["ball", "--gravity", "NaN"], &["gravity"]);
    assert_refused(&["ball", "--gravity", "-1"], &["gravity"]);
    assert_refused(&["ball", "--viscosity", "0"], &["viscosity"]);
    assert_refused(&["ball", "--rho-s", "inf"], &["rho-s"]);
    assert_refused(&["ball", "--rho-f", "-1000"], &["rho-f"]);
    assert_refused(&["ball", "--lambda-s", "-2e4"], &["lambda-s"]);
    assert_refused(&["ball", "--refinements", "0"], &["refinements"]);
    assert_refused(&["ball", "--refinements", "30"], &["refinements"]);
    assert_refused(&["ball", "--cut-depth", "9"], &["cut-depth"]);
    assert_refused(
        &[
            "ball",
            "--adaptive",
            "interface",
            "--refinements",
            "4",
            "--base-refinements",
            "5",
        ],
        &["base-refinements"],
    );
    assert_refused(&["ball", "--adaptive", "dwr"], &["adaptive", "interface"]);
    // h = 2^-9: 5.3e6 unknowns, far beyond the memory of any machine this runs on
    assert_refused(&["ball", "--refinements", "9"], &["refinements", "GB"]);
}

#[test]
fn tiny_csm1_run_writes_record_steps_and_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_in(
        dir.path(),
        &[
            "csm1",
            "--element",
            "q1",
            "--level",
            "2",
            "--max-steps",
            "2",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    let out = dir.path().join("output/csm1");
    let rec = read_json(&out.join("record.json"));
    assert_eq!(rec["benchmark"], "csm1");
    assert_eq!(rec["parameters"]["level"], 2);
    assert_eq!(rec["parameters"]["element"], "q1");
    let cycles = rec["cycles"].as_array().unwrap();
    assert_eq!(cycles.len(), 1);
    let c = &cycles[0];
    for k in ["n_dofs", "n_cells", "h_min"] {
        assert!(c[k].as_f64().unwrap() > 0.0, "{k}: {c}");
    }
    for k in ["ux_a", "uy_a", "gravity", "steps"] {
        assert!(
            c["values"][k].as_f64().is_some_and(f64::is_finite),
            "{k}: {c}"
        );
    }
    // Two steps of the gravity ramp: the tip has started to move down.
    assert!(c["values"]["uy_a"].as_f64().unwrap() < 0.0, "{c}");
    let steps = std::fs::read_to_string(out.join("csm1_g2_steps.jsonl")).unwrap();
    let steps: Vec<Value> = steps
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(steps.len(), 2);
    for f in ["csm1_g2.vtu", "csm1_g2_bar.png", "csm1_g2_tip.png"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let s = stdout(&o);
    assert!(
        s.contains("u_y(A)") && s.contains("stationary = false"),
        "{s}"
    );
}

#[test]
fn csm1_newton_failure_prints_the_history_and_keeps_the_files() {
    let dir = tempfile::tempdir().unwrap();
    let o = run_in(
        dir.path(),
        &[
            "csm1",
            "--element",
            "q1",
            "--level",
            "2",
            "--newton-max-iter",
            "1",
            "--dt-min",
            "0.05",
        ],
    );
    assert_fails(&o, 1, &["residual history", "record.json", "steps.jsonl"]);
    let out = dir.path().join("output/csm1");
    let rec = read_json(&out.join("record.json"));
    assert_eq!(rec["cycles"].as_array().unwrap().len(), 0);
    assert!(out.join("csm1_g2_steps.jsonl").is_file());
}

#[test]
fn bad_csm1_input_is_named_before_anything_runs() {
    assert_refused(&["csm1", "--viscosity", "0"], &["viscosity"]);
    assert_refused(&["csm1", "--level", "0"], &["level"]);
    assert_refused(&["csm1", "--rho-s", "nan"], &["rho-s"]);
    assert_refused(&["csm1", "--gravity", "2,inf"], &["gravity"]);
    assert_refused(&["csm1", "--dt", "1e-300"], &["dt", "1e-9"]);
    assert_refused(&["csm1", "--t-end", "0"], &["t-end"]);
    assert_refused(&["csm1", "--refinements", "30"], &["refinements"]);
    assert_refused(&["csm1", "--max-steps", "0"], &["max-steps"]);
    assert_refused(&["csm1", "--cut-depth", "7"], &["cut-depth"]);
    // level 12: about 2e6 unknowns of the five-field system
    assert_refused(&["csm1", "--level", "12"], &["level", "GB"]);
}
