//! Every user mistake of issue 3, for every subcommand: a message naming the problem, exit code
//! 2, nothing computed or written, no panic. Odd values (huge, tiny, NaN, zero), odd config files
//! (empty, an array, a directory), an output path that cannot be created, and problems too large
//! for the memory (with `EULERFSI_MEMORY` standing in for a small machine). Nothing here solves
//! anything except the one empty-config run on the smallest DFG mesh.

use std::path::Path;
use std::process::Output;

use assert_cmd::Command;

fn run_env(cwd: &Path, env: &[(&str, &str)], args: &[&str]) -> Output {
    let mut cmd = Command::cargo_bin("eulerfsi").unwrap();
    // A refusal is immediate; a run that was not refused is cut short and fails the test.
    cmd.current_dir(cwd)
        .args(args)
        .timeout(std::time::Duration::from_secs(30));
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().unwrap()
}

/// `args` is refused with exit code 2, a message containing every needle, and no output.
fn refused_env(env: &[(&str, &str)], args: &[&str], needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let o = run_env(dir.path(), env, args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: stderr: {err}");
    assert!(err.contains("error:"), "{args:?}: stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` not in stderr: {err}");
    }
    assert!(!err.contains("panicked"), "{args:?}: stderr: {err}");
    assert!(
        !dir.path().join("output").exists(),
        "{args:?} wrote output before refusing"
    );
}

fn refused(args: &[&str], needles: &[&str]) {
    refused_env(&[], args, needles);
}

const ALL: [&str; 4] = ["dfg", "csm1", "fsi1", "ball"];

#[test]
fn unknown_benchmark_is_named() {
    refused(&["fsi3"], &["fsi3"]);
    refused(&["--output", "x", "dgf"], &["dgf"]);
}

#[test]
fn non_positive_and_non_finite_physics_in_every_subcommand() {
    for sub in ALL {
        for (flag, value) in [
            ("--viscosity", "0"),
            ("--viscosity", "-1e-3"),
            ("--rho-f", "0"),
            ("--rho-f", "NaN"),
            ("--viscosity", "inf"),
        ] {
            refused(&[sub, flag, value], &[&flag[2..]]);
        }
        refused(&[sub, "--rho-f", "1e3x"], &["rho-f"]);
    }
    for sub in ["csm1", "fsi1", "ball"] {
        refused(&[sub, "--rho-s", "-1"], &["rho-s"]);
        refused(&[sub, "--mu-s", "0"], &["mu-s"]);
        refused(&[sub, "--lambda-s", "-inf"], &["lambda-s"]);
        refused(&[sub, "--gravity", "nan"], &["gravity"]);
    }
    for sub in ["dfg", "fsi1"] {
        refused(&[sub, "--inflow", "-0.2"], &["inflow"]);
        refused(&[sub, "--inflow", "0"], &["inflow"]);
    }
}

#[test]
fn odd_numerical_options_in_every_subcommand() {
    for sub in ALL {
        refused(&[sub, "--refinements", "30"], &["refinements"]);
        refused(&[sub, "--refinements", "300"], &["refinements"]);
        refused(&[sub, "--refinements", "-1"], &["refinements"]);
        refused(&[sub, "--newton-max-iter", "0"], &["newton-max-iter"]);
        refused(&[sub, "--newton-tol", "0"], &["newton-tol"]);
        refused(&[sub, "--threads", "0"], &["threads"]);
        refused(&[sub, "--threads", "100000"], &["threads", "1024"]);
    }
    for sub in ["dfg", "csm1", "fsi1"] {
        refused(&[sub, "--element", "q3"], &["q3"]);
    }
    for sub in ["dfg", "fsi1"] {
        refused(&[sub, "--cycles", "0"], &["cycles"]);
        refused(&[sub, "--cycles", "1000000000000"], &["cycles", "100"]);
        refused(&[sub, "--max-dofs", "0"], &["max-dofs"]);
    }
    // The linear solver: a value that is not one of them names the flag and the choices.
    refused(
        &["dfg", "--solver", "lu"],
        &["--solver", "lu", "direct", "gmres-mg"],
    );
    refused(&["dfg", "--solver", ""], &["--solver"]);
    for t in ["0", "1", "-1e-6", "nan", "x"] {
        refused(
            &["dfg", "--solver", "gmres-mg", "--gmres-tol", t],
            &["gmres-tol"],
        );
    }
    refused(
        &["dfg", "--solver", "gmres-mg", "--adaptive", "dwr"],
        &["solver", "uniform"],
    );
    for c in ["1", "-0.1", "nan", "x"] {
        refused(
            &["dfg", "--adaptive", "dwr", "--coarsen-below", c],
            &["coarsen-below"],
        );
    }
    refused(&["ball", "--dt", "1e-300"], &["dt"]);
    refused(&["csm1", "--dt", "1e-300"], &["dt"]);
    refused(&["csm1", "--dt-max", "nan"], &["dt-max"]);
    refused(&["ball", "--t-end", "inf"], &["t-end"]);
}

#[test]
fn too_large_for_the_memory_in_every_subcommand() {
    // A machine of 1 GB: dfg with 6 meshes (up to 1.2M unknowns, 9 GB; the default 4 meshes
    // up to 75k would fit), fsi1 with four meshes (130k unknowns, 2.6 GB with the multifrontal
    // LU; the default three, 34k, fit), the default fsi1 with faer's LU (34k, 2 GB) and the
    // default ball (h = 2^-5, 21k unknowns, 1.3 GB) do not fit; the default csm1 (level 4,
    // 11k unknowns, 0.6 GB) does not fit in 0.1 GB.
    let small = [("EULERFSI_MEMORY", "1e9")];
    refused_env(&small, &["dfg", "--cycles", "6"], &["max-dofs", "GB"]);
    refused_env(&small, &["fsi1", "--cycles", "4"], &["max-dofs", "GB"]);
    refused_env(&small, &["fsi1", "--colamd-lu"], &["max-dofs", "GB"]);
    refused_env(&small, &["ball"], &["refinements", "GB"]);
    refused_env(&[("EULERFSI_MEMORY", "1e8")], &["csm1"], &["level", "GB"]);
    // whatever the machine: meshes of millions of unknowns of the five-field system
    refused(&["csm1", "--level", "12"], &["level", "GB"]);
    refused(&["ball", "--refinements", "9"], &["refinements", "GB"]);
    refused(&["fsi1", "--max-dofs", "1500000"], &["max-dofs"]);
    refused(
        &["fsi1", "--colamd-lu", "--max-dofs", "500000"],
        &["max-dofs"],
    );
    refused(&["dfg", "--max-dofs", "50000000"], &["max-dofs"]);
}

/// `fsi1 --max-level` caps DWR meshes only, above the global refinements.
#[test]
fn fsi1_max_level_needs_dwr_and_a_level_above_the_refinements() {
    refused(
        &["fsi1", "--max-level", "5"],
        &["max-level", "adaptive dwr"],
    );
    refused(
        &[
            "fsi1",
            "--adaptive",
            "dwr",
            "--refinements",
            "2",
            "--max-level",
            "2",
        ],
        &["max-level", "got 2"],
    );
}

#[test]
fn odd_config_files_in_every_subcommand() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let array = write("array.json", "[1, 2]");
    let string = write("string.json", "\"dfg\"");
    let empty_json = write("empty.json", "");
    let bad_toml = write("bad.toml", "viscosity = = 1\n");
    let wrong_type = write("wrong.toml", "refinements = \"three\"\n");
    let unknown = write("unknown.toml", "viscosityy = 1e-3\n");
    let huge = write("huge.toml", "refinements = 300\n");
    let bad_value = write("bad_value.json", "{\"viscosity\": -1.0}");
    let folder = dir.path().to_str().unwrap().to_string();
    for sub in ALL {
        refused(&["--config", &array, sub], &["array.json", "table"]);
        refused(&["--config", &string, sub], &["string.json", "table"]);
        refused(&["--config", &empty_json, sub], &["empty.json", "JSON"]);
        refused(&["--config", &bad_toml, sub], &["bad.toml", "TOML"]);
        refused(&["--config", &wrong_type, sub], &["`refinements`"]);
        refused(&["--config", &unknown, sub], &["`viscosityy`"]);
        refused(&["--config", &huge, sub], &["`refinements`"]);
        refused(&["--config", &bad_value, sub], &["viscosity"]);
        refused(&["--config", &folder, sub], &["config"]);
    }
}

#[test]
fn empty_toml_config_means_the_defaults() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("empty.toml");
    std::fs::write(&cfg, "").unwrap();
    let o = run_env(
        dir.path(),
        &[],
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--quiet",
            "dfg",
            "--refinements",
            "1",
            "--cycles",
            "1",
            "--no-vtu",
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(dir.path().join("output/dfg/record.json").is_file());
}

#[test]
fn unwritable_output_directory_in_every_subcommand() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a_file");
    std::fs::write(&file, "not a directory").unwrap();
    let out = file.join("out");
    let out = out.to_str().unwrap();
    // the cheapest valid run of each benchmark, so that only the directory is wrong
    for args in [
        &["dfg", "--refinements", "1", "--cycles", "1"][..],
        &[
            "csm1",
            "--element",
            "q1",
            "--level",
            "2",
            "--max-steps",
            "1",
        ][..],
        &["fsi1", "--refinements", "1", "--cycles", "1"][..],
        &[
            "ball",
            "--refinements",
            "2",
            "--dt",
            "0.01",
            "--t-end",
            "0.01",
        ][..],
    ] {
        let mut a = vec!["--output", out];
        a.extend(args);
        refused(&a, &[out]);
    }
}
