//! Helpers shared by the command-line tests: run `eulerfsi` as a process and judge its exit
//! code and messages.
#![allow(dead_code)] // each test crate uses a subset

use std::path::Path;
use std::process::Output;

use assert_cmd::Command;

/// Runs `eulerfsi args...` in `cwd` (so a default `output/` lands in a temporary folder).
pub fn run_in(cwd: &Path, args: &[&str]) -> Output {
    Command::cargo_bin("eulerfsi")
        .unwrap()
        .current_dir(cwd)
        .args(args)
        .output()
        .unwrap()
}

pub fn run(args: &[&str]) -> Output {
    let dir = tempfile::tempdir().unwrap();
    run_in(dir.path(), args)
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The run failed with `code`, said `error:` and every one of `needles`, and did not panic.
pub fn assert_fails(o: &Output, code: i32, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "stderr: {err}");
    assert!(err.contains("error:"), "stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` not in stderr: {err}");
    }
    assert!(!err.contains("panicked"), "stderr: {err}");
    assert!(!err.contains("RUST_BACKTRACE"), "stderr: {err}");
}

/// The JSON file at `path` (a run's `record.json`, ...), with the path in the panic message.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}
