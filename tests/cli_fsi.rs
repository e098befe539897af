//! `eulerfsi fsi1` and `eulerfsi csm1` as their users meet them: help, validation errors (exit
//! code 2, the option named, no panic) and a small fsi1 run whose record carries the contract's
//! keys. The fsi1 run uses the coarsest Turek–Hron mesh (2320 unknowns with the default 21
//! downstream columns, about a second).

mod common;
use common::{assert_fails, read_json, run, run_in, stderr};
use serde_json::Value;

/// `--output OUT fsi1 --refinements 1 --cycles CYCLES --no-vtu` and `extra`: a cheap fsi1 run
/// on the coarsest mesh.
fn small_fsi1<'a>(out: &'a str, cycles: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![
        "--output",
        out,
        "fsi1",
        "--refinements",
        "1",
        "--cycles",
        cycles,
        "--no-vtu",
    ];
    args.extend_from_slice(extra);
    args
}

#[test]
fn help_explains_the_fsi_options_with_units() {
    for (sub, flags) in [
        (
            "fsi1",
            &[
                "--rho-f",
                "--viscosity",
                "--rho-s",
                "--mu-s",
                "--lambda-s",
                "--inflow",
                "--element",
                "--refinements",
                "--adaptive",
                "--cycles",
                "--max-dofs",
                "--cut-depth",
                "--alpha-u",
                "--geometry-tol",
                "--cut-rule",
                "--fixed-root",
                "--downstream-columns",
                "[default: 21]",
                "--no-lagged-lu",
                "--colamd-lu",
                "Defaults: three uniform meshes",
                "KG/M3",
                "PA",
                "14.2940",
            ][..],
        ),
        (
            "csm1",
            &[
                "--gravity",
                "--rho-s",
                "--mu-s",
                "--lambda-s",
                "--element",
                "--level",
                "--ramp-time",
                "--dt",
                "--t-end",
                "--max-move",
                "--goal",
                "--cycles",
                "--max-dofs",
                "dwr",
                "m/s²",
                "-66.10",
            ][..],
        ),
    ] {
        let o = run(&[sub, "--help"]);
        assert!(o.status.success());
        let text = String::from_utf8_lossy(&o.stdout);
        for f in flags {
            assert!(text.contains(f), "`{f}` not in `{sub} --help`:\n{text}");
        }
    }
}

#[test]
fn bad_fsi_and_csm_input_is_named() {
    assert_fails(&run(&["fsi1", "--mu-s", "-1"]), 2, &["mu-s"]);
    assert_fails(&run(&["fsi1", "--inflow", "nan"]), 2, &["inflow"]);
    assert_fails(
        &run(&["fsi1", "--adaptive", "dwr", "--element", "q2"]),
        2,
        &["adaptive"],
    );
    // The cap follows the LU: 1e6 with the multifrontal LU (the default), 4e5 with faer's.
    assert_fails(
        &run(&["fsi1", "--max-dofs", "1500000"]),
        2,
        &["max-dofs", "multifrontal"],
    );
    assert_fails(
        &run(&["fsi1", "--colamd-lu", "--max-dofs", "500000"]),
        2,
        &["max-dofs", "colamd-lu"],
    );
    assert_fails(&run(&["fsi1", "--refinements", "0"]), 2, &["refinements"]);
    assert_fails(&run(&["fsi1", "--cut-depth", "9"]), 2, &["cut-depth"]);
    assert_fails(
        &run(&["fsi1", "--refinements", "6", "--max-dofs", "1000"]),
        2,
        &["max-dofs"],
    );
    assert_fails(
        &run(&["fsi1", "--downstream-columns", "0"]),
        2,
        &["downstream-columns"],
    );
    // The fixed root is a placement of the locally modified patches' nodes; the old switches of
    // the defaults do not combine with their opt-outs.
    for (a, b) in [
        ("--fixed-root", "--cut-rule"),
        ("--locally-modified", "--cut-rule"),
        ("--lagged-lu", "--no-lagged-lu"),
        ("--multifrontal", "--colamd-lu"),
    ] {
        assert_fails(&run(&["fsi1", a, b]), 2, &[a, b]);
    }
    for flag in ["--fixed-root", "--locally-modified"] {
        assert_fails(
            &run(&["fsi1", flag, "--element", "q2"]),
            2,
            &[&flag[2..], "q1"],
        );
    }
    // A config file cannot combine them either.
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("fsi1.toml");
    std::fs::write(&cfg, "fixed-root = true\ncut-rule = true\n").unwrap();
    assert_fails(
        &run(&["--config", cfg.to_str().unwrap(), "fsi1"]),
        2,
        &["fixed-root", "cut-rule"],
    );
    assert_fails(&run(&["csm1", "--gravity", "-2"]), 2, &["gravity"]);
    assert_fails(&run(&["csm1", "--level", "20"]), 2, &["level"]);
    assert_fails(&run(&["csm1", "--dt", "0"]), 2, &["dt"]);
    assert_fails(
        &run(&["csm1", "--dt", "0.5", "--dt-max", "0.1"]),
        2,
        &["dt-max"],
    );
    assert_fails(&run(&["csm1", "--lambda-s", "-1e7"]), 2, &["lambda-s"]);
    // `--adaptive dwr`: Q1 only (csm1's default element is q2), one gravity, valid cycles and
    // max-dofs, a known goal.
    for (args, flag) in [
        (&["csm1", "--adaptive", "dwr"][..], "adaptive"),
        (
            &["csm1", "--adaptive", "dwr", "--element", "q2"][..],
            "adaptive",
        ),
        (
            &[
                "csm1",
                "--adaptive",
                "dwr",
                "--element",
                "q1",
                "--gravity",
                "2,4",
            ][..],
            "gravity",
        ),
        (
            &[
                "csm1",
                "--adaptive",
                "dwr",
                "--element",
                "q1",
                "--cycles",
                "0",
            ][..],
            "cycles",
        ),
        (
            &[
                "csm1",
                "--adaptive",
                "dwr",
                "--element",
                "q1",
                "--cycles",
                "101",
            ][..],
            "cycles",
        ),
        (
            &[
                "csm1",
                "--adaptive",
                "dwr",
                "--element",
                "q1",
                "--max-dofs",
                "1000",
            ][..],
            "max-dofs",
        ),
        (
            &[
                "csm1",
                "--adaptive",
                "dwr",
                "--element",
                "q1",
                "--max-dofs",
                "-5",
            ][..],
            "max-dofs",
        ),
        (
            &[
                "csm1",
                "--adaptive",
                "dwr",
                "--element",
                "q1",
                "--goal",
                "uz",
            ][..],
            "goal",
        ),
    ] {
        assert_fails(&run(args), 2, &[flag]);
    }
}

/// `csm1 --adaptive dwr` on the coarsest mesh that holds the bar (level 2, 4370 unknowns):
/// two cycles, each record with a finite estimate and effectivity (against u_y = −66.10e-3),
/// the second mesh larger. `--t-end 20`: on the refined mesh the tip ends in a two-state limit
/// cycle of 3 % in u_x (quadrature points flipping phase), above the stationary test's
/// tolerance, and the path would run to the default t_end = 200 s (111 steps, 90 s of CPU).
#[test]
fn csm1_dwr_cycles_record_estimate_and_effectivity() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dwr");
    let o = run_in(
        dir.path(),
        &[
            "--output",
            out.to_str().unwrap(),
            "csm1",
            "--adaptive",
            "dwr",
            "--element",
            "q1",
            "--refinements",
            "1",
            "--level",
            "2",
            "--ramp-time",
            "1",
            "--cycles",
            "2",
            "--t-end",
            "20",
            "--no-vtu",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec: Value = read_json(&out.join("record.json"));
    assert_eq!(rec["benchmark"], "csm1");
    let cycles = rec["cycles"].as_array().unwrap();
    assert_eq!(cycles.len(), 2);
    let n: Vec<u64> = cycles
        .iter()
        .map(|c| c["n_dofs"].as_u64().unwrap())
        .collect();
    assert!(n[1] > n[0], "the DWR step refined nothing: {n:?}");
    for c in cycles {
        let v = &c["values"];
        let eta = v["estimate"].as_f64().unwrap();
        let eff = v["effectivity"].as_f64().unwrap();
        let uy = v["uy_a"].as_f64().unwrap();
        assert!(eta.is_finite() && eff.is_finite(), "{c}");
        assert_eq!(v["goal"].as_f64().unwrap(), uy);
        // Q1 locks: the coarse bar bends too little.
        assert!(uy < 0.0 && uy > -66.10e-3, "u_y(A) = {uy}");
        assert!((eff - eta / (-66.10e-3 - uy)).abs() <= 1e-9 * eff.abs().max(1.0));
    }
}

#[test]
fn tiny_fsi1_run_writes_the_record_and_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = run_in(
        dir.path(),
        &[
            "--output",
            out.to_str().unwrap(),
            "fsi1",
            "--refinements",
            "1",
            "--cycles",
            "1",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec: Value = read_json(&out.join("record.json"));
    assert_eq!(rec["benchmark"], "fsi1");
    let p = &rec["parameters"];
    assert_eq!(p["mu-s"].as_f64(), Some(5e5));
    // The defaults: locally modified patches, 21 downstream columns (no mesh line on the bar's
    // tip), the multifrontal LU reused over Newton steps.
    assert_eq!(p["locally-modified"], true);
    assert_eq!(p["cut-rule"], false);
    assert_eq!(p["downstream-columns"], 21);
    assert_eq!(p["lagged-lu"], true);
    assert_eq!(p["multifrontal"], true);
    let cycles = rec["cycles"].as_array().unwrap();
    assert_eq!(cycles.len(), 1);
    let c = &cycles[0];
    assert_eq!(c["n_dofs"].as_u64(), Some(2320));
    assert!(c["values"]["factorizations"].as_f64().is_some(), "{c}");
    for key in [
        "drag",
        "lift",
        "drag_boundary",
        "lift_boundary",
        "ux_a",
        "uy_a",
    ] {
        let v = c["values"][key].as_f64();
        assert!(v.is_some_and(f64::is_finite), "{key}: {v:?}");
    }
    // The coarsest mesh is far from the reference but the drag has the right size and sign.
    let drag = c["values"]["drag"].as_f64().unwrap();
    assert!(drag > 10.0 && drag < 40.0, "drag {drag}");
    for f in [
        "fsi1_00.vtu",
        "fsi1_convergence.png",
        "fsi1_last_velocity.png",
        "fsi1_last_mesh.png",
        "fsi1_last_tip.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("drag residual") && text.contains("record.json"));
}

/// `--cut-rule` switches back to the cut-cell rule (another solution on the same mesh), the
/// record says so, and `--downstream-columns 22` gives the library's coarse mesh with a line on
/// the bar's tip (2410 unknowns on the first mesh).
#[test]
fn fsi1_cut_rule_and_22_columns_switch_the_defaults_off() {
    let dir = tempfile::tempdir().unwrap();
    let mut drags = Vec::new();
    for (name, extra, n_dofs) in [
        ("modified", &[][..], 2320),
        ("cut", &["--cut-rule"][..], 2320),
        (
            "cut22",
            &["--cut-rule", "--downstream-columns", "22"][..],
            2410,
        ),
    ] {
        let out = dir.path().join(name);
        let o = run_in(dir.path(), &small_fsi1(out.to_str().unwrap(), "1", extra));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let rec: Value = read_json(&out.join("record.json"));
        let p = &rec["parameters"];
        let cut = !extra.is_empty();
        assert_eq!(p["cut-rule"], cut, "{name}");
        assert_eq!(p["locally-modified"], !cut, "{name}");
        let c = &rec["cycles"][0];
        assert_eq!(c["n_dofs"].as_u64(), Some(n_dofs), "{name}");
        drags.push(c["values"]["drag"].as_f64().unwrap());
    }
    let differ = |a: f64, b: f64| (a - b).abs() > 1e-3 * a.abs();
    assert!(differ(drags[0], drags[1]), "{drags:?}");
    assert!(differ(drags[1], drags[2]), "{drags:?}");
}

#[test]
fn fsi1_dwr_cycles_record_estimate_and_effectivity() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dwr");
    let o = run_in(
        dir.path(),
        &small_fsi1(out.to_str().unwrap(), "2", &["--adaptive", "dwr"]),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec: Value = read_json(&out.join("record.json"));
    let cycles = rec["cycles"].as_array().unwrap();
    assert_eq!(cycles.len(), 2);
    let n: Vec<u64> = cycles
        .iter()
        .map(|c| c["n_dofs"].as_u64().unwrap())
        .collect();
    assert!(n[1] > n[0], "the DWR step refined nothing: {n:?}");
    for c in cycles {
        let eta = c["values"]["estimate"].as_f64().unwrap();
        let drag = c["values"]["drag"].as_f64().unwrap();
        let eff = c["values"]["effectivity"].as_f64().unwrap();
        // The coarse-mesh drag is too large; the estimate must say so (η ≈ J - J_h < 0).
        assert!(drag > 14.294 && eta < 0.0, "drag {drag}, estimate {eta}");
        assert!((eff - eta / (14.294 - drag)).abs() < 1e-3 * eff.abs());
    }
}

#[test]
fn fsi1_newton_failure_prints_history_and_keeps_the_record() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = run_in(
        dir.path(),
        &[
            "--output",
            out.to_str().unwrap(),
            "fsi1",
            "--refinements",
            "1",
            "--cycles",
            "1",
            "--newton-max-iter",
            "1",
        ],
    );
    assert_fails(&o, 1, &["Newton", "residual history", "record.json"]);
    let rec: Value = read_json(&out.join("record.json"));
    assert_eq!(rec["benchmark"], "fsi1");
    assert_eq!(rec["parameters"]["newton-max-iter"], 1);
    assert_eq!(rec["cycles"].as_array().unwrap().len(), 0);
}

#[test]
fn lagged_lu_gives_the_same_fsi1_solution_with_fewer_factorizations() {
    let dir = tempfile::tempdir().unwrap();
    let mut records = Vec::new();
    // `--no-lagged-lu` against the default (the lagged LU).
    for lagged in [false, true] {
        let out = dir.path().join(format!("lagged_{lagged}"));
        let extra: &[&str] = if lagged { &[] } else { &["--no-lagged-lu"] };
        let o = run_in(dir.path(), &small_fsi1(out.to_str().unwrap(), "2", extra));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let rec: Value = read_json(&out.join("record.json"));
        records.push(rec["cycles"].as_array().unwrap().clone());
    }
    for (direct, lagged) in records[0].iter().zip(&records[1]) {
        for key in ["drag", "lift", "drag_boundary", "uy_a"] {
            let (a, b) = (
                direct["values"][key].as_f64().unwrap(),
                lagged["values"][key].as_f64().unwrap(),
            );
            assert!((a - b).abs() <= 1e-7 * a.abs(), "{key}: {a} vs {b}");
        }
        assert!(direct["values"].get("factorizations").is_none());
        let f = lagged["values"]["factorizations"].as_f64().unwrap();
        let reuses = lagged["values"]["lu_reuses"].as_f64().unwrap();
        let newton = lagged["newton_iterations"].as_f64().unwrap();
        assert!(f >= 1.0 && reuses >= 1.0, "{lagged}");
        assert!(f < newton, "{f} factorizations for {newton} Newton steps");
    }
}

/// `fsi1 --adaptive graded`: the first `interface` mesh refined uniformly per cycle, on the
/// cheapest setting (`--refinements 1`: 4390 and 16,620 unknowns, about 4 s). Every cell splits
/// in four, so the cells grow by exactly 4, the unknowns by a little less and h_min about
/// halves (not exactly: the cells on the cylinder are curved). A machine of 2 GB
/// (`EULERFSI_MEMORY`) holds the study: the memory check counts the graded meshes (17,560
/// unknowns at most, 1.1 GB), not --max-dofs (200,000: 12 GB).
#[test]
fn fsi1_graded_refines_the_first_interface_mesh_uniformly() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("graded");
    let o = assert_cmd::Command::cargo_bin("eulerfsi")
        .unwrap()
        .current_dir(dir.path())
        .env("EULERFSI_MEMORY", "2e9")
        .args(small_fsi1(
            out.to_str().unwrap(),
            "2",
            &["--adaptive", "graded"],
        ))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec: Value = read_json(&out.join("record.json"));
    assert_eq!(rec["parameters"]["adaptive"], "graded");
    let cycles = rec["cycles"].as_array().unwrap();
    assert_eq!(cycles.len(), 2);
    let get = |c: &Value, k: &str| c[k].as_f64().unwrap();
    let (c0, c1) = (&cycles[0], &cycles[1]);
    // Cycle 0 is the first `interface` mesh: --refinements 1, the band at level 2.
    assert_eq!(c0["n_dofs"].as_u64(), Some(4390), "{c0}");
    assert_eq!(
        c1["n_cells"].as_u64().unwrap(),
        4 * c0["n_cells"].as_u64().unwrap()
    );
    let dofs = get(c1, "n_dofs") / get(c0, "n_dofs");
    assert!(dofs > 3.5 && dofs < 4.0, "unknowns grew by {dofs}");
    let h = get(c1, "h_min") / get(c0, "h_min");
    assert!((h - 0.5).abs() < 0.05, "h_min shrank by {h}");
    let err = |c: &Value| (c["values"]["drag"].as_f64().unwrap() / 14.2940 - 1.0).abs();
    for c in cycles {
        assert!(err(c) < 0.05, "residual drag {}", c["values"]["drag"]);
    }
    assert!(err(c1) < err(c0), "{} then {}", c0["values"], c1["values"]);
}

/// `graded` is fsi1's: dfg refuses it on the command line and in a config file; fsi1 takes it
/// from a config file too, and counts the graded meshes' unknowns before it starts (the first
/// mesh with --refinements 2 has 12,860, above the uniform estimate of 10,800).
#[test]
fn graded_is_fsi1_only_and_its_unknowns_are_checked_up_front() {
    assert_fails(
        &run(&["dfg", "--adaptive", "graded"]),
        2,
        &["--adaptive", "graded"],
    );
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("graded.toml");
    std::fs::write(
        &cfg,
        "adaptive = \"graded\"\nrefinements = 2\nmax-dofs = 12000\n",
    )
    .unwrap();
    let cfg = cfg.to_str().unwrap();
    assert_fails(&run(&["--config", cfg, "dfg"]), 2, &["adaptive", "graded"]);
    let needles = ["max-dofs", "first mesh of `--adaptive graded`", "12860"];
    assert_fails(&run(&["--config", cfg, "fsi1"]), 2, &needles);
    assert_fails(
        &run(&[
            "fsi1",
            "--adaptive",
            "graded",
            "--refinements",
            "2",
            "--max-dofs",
            "12000",
        ]),
        2,
        &needles,
    );
    // A machine of 4 GB: the graded meshes up to 194,960 unknowns (bound 205,760) do not fit.
    let o = assert_cmd::Command::cargo_bin("eulerfsi")
        .unwrap()
        .current_dir(dir.path())
        .env("EULERFSI_MEMORY", "4e9")
        .args(["fsi1", "--adaptive", "graded", "--refinements", "2"])
        .timeout(std::time::Duration::from_secs(30))
        .output()
        .unwrap();
    assert_fails(&o, 2, &["max-dofs", "2.058e5", "GB"]);
    assert!(!dir.path().join("output").exists());
}

#[test]
fn fsi1_says_when_max_dofs_leaves_cycles_out() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("capped");
    // The first uniform mesh (2,410 unknowns) fits under the cap, the second does not.
    let o = run_in(
        dir.path(),
        &small_fsi1(out.to_str().unwrap(), "3", &["--max-dofs", "5000"]),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let rec: Value = read_json(&out.join("record.json"));
    let ran = rec["cycles"].as_array().unwrap().len();
    assert!(ran < 3, "the cap left no cycle out: {ran}");
    assert!(
        stderr(&o).contains(&format!("{ran} of 3 cycles ran")),
        "{}",
        stderr(&o)
    );
    // Without the cap all cycles run and nothing is said.
    let full = dir.path().join("full");
    let o = run_in(dir.path(), &small_fsi1(full.to_str().unwrap(), "2", &[]));
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("cycles ran"), "{}", stderr(&o));
}
