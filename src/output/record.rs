//! The JSON run record: what was run, with which parameters, and what came out of every
//! refinement cycle; plus a line-oriented JSON writer for time series.
//!
//! * [`RecordWriter`] owns an output directory and keeps `DIR/record.json` up to date: the
//!   whole [`RunRecord`] is rewritten *atomically* (written to a temporary file in the same
//!   directory, synced, then renamed over the old file) after every
//!   [`RecordWriter::push_cycle`]. An interrupted run therefore always leaves a complete,
//!   parseable record containing every cycle that finished.
//! * [`SeriesWriter`] appends one JSON object per line to `DIR/series.jsonl` (the "JSON
//!   lines" format) and flushes after every line, so a time-dependent run can be monitored
//!   with `tail -f` and resumed with [`read_series`].
//!
//! # Non-finite numbers
//! JSON has no NaN or infinity. Non-finite `f64` values are written as `null` (never as an
//! invalid token such as `NaN`), and `null` is read back as `f64::NAN` in the `f64` fields of
//! [`CycleRecord`]. Infinities therefore come back as NaN. In rows written by
//! [`SeriesWriter::write_row`] non-finite numbers become `null` as well.
//!
//! Finite numbers are written in the shortest form that round-trips; reading them back with
//! `serde_json` is exact only with its `float_roundtrip` feature (otherwise the last bit of
//! a 17-digit value may differ).

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::error::{Error, Result};

/// File name of the run record inside the output directory.
pub const RECORD_FILE: &str = "record.json";
/// File name of the time series inside the output directory.
pub const SERIES_FILE: &str = "series.jsonl";

/// Documented keys of [`CycleRecord::values`]. Other keys may be added freely.
pub mod keys {
    /// Drag coefficient (or force) from the volume-integral evaluation.
    pub const DRAG: &str = "drag";
    /// Lift coefficient (or force) from the volume-integral evaluation.
    pub const LIFT: &str = "lift";
    /// Drag from the boundary-integral evaluation (for comparison with [`DRAG`]).
    pub const DRAG_BOUNDARY: &str = "drag_boundary";
    /// Lift from the boundary-integral evaluation (for comparison with [`LIFT`]).
    pub const LIFT_BOUNDARY: &str = "lift_boundary";
    /// fsi-1: the solid (bar base) part of [`DRAG_BOUNDARY`].
    pub const DRAG_BOUNDARY_BASE: &str = "drag_boundary_base";
    /// Pressure difference between the two benchmark points.
    pub const DP: &str = "dp";
    /// x-displacement of the structure at the control point A.
    pub const UX_A: &str = "ux_a";
    /// y-displacement of the structure at the control point A.
    pub const UY_A: &str = "uy_a";
    /// A posteriori error estimate of the goal functional.
    pub const ESTIMATE: &str = "estimate";
    /// Effectivity index: estimate divided by the true (reference) error.
    pub const EFFECTIVITY: &str = "effectivity";
    /// All documented keys.
    pub const ALL: [&str; 10] = [
        DRAG,
        LIFT,
        DRAG_BOUNDARY,
        LIFT_BOUNDARY,
        DRAG_BOUNDARY_BASE,
        DP,
        UX_A,
        UY_A,
        ESTIMATE,
        EFFECTIVITY,
    ];
}

/// Everything about one run: the benchmark, every parameter used, and one entry per
/// completed refinement cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Name of the benchmark or configuration that was run (e.g. `"fsi2"`).
    pub benchmark: String,
    /// Every parameter used, including defaults that were not given explicitly.
    pub parameters: Map<String, Value>,
    /// One entry per completed cycle, in the order they finished.
    #[serde(default)]
    pub cycles: Vec<CycleRecord>,
    /// When the run started; free-form (the writer uses ISO 8601 UTC).
    #[serde(default)]
    pub started: String,
    /// Version of `eulerfsi` that produced the record.
    #[serde(default)]
    pub eulerfsi_version: String,
}

/// The results of one refinement cycle (or one time step of interest).
///
/// The `f64` fields are written as `null` when not finite and read back as NaN.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CycleRecord {
    /// Cycle number, starting at 0.
    pub cycle: usize,
    /// Number of degrees of freedom.
    pub n_dofs: usize,
    /// Number of active cells.
    pub n_cells: usize,
    /// Smallest cell diameter.
    #[serde(with = "nullable_f64")]
    pub h_min: f64,
    /// Newton iterations spent in this cycle (summed over time steps if time-dependent).
    pub newton_iterations: usize,
    /// Wall-clock seconds per phase (e.g. `"assemble"`, `"solve"`, `"estimate"`).
    #[serde(default, with = "nullable_f64_map")]
    pub times: BTreeMap<String, f64>,
    /// Computed quantities. Documented keys (see [`keys`]): `drag`, `lift`,
    /// `drag_boundary`, `lift_boundary`, `dp`, `ux_a`, `uy_a`, `estimate`, `effectivity`.
    #[serde(default, with = "nullable_f64_map")]
    pub values: BTreeMap<String, f64>,
    /// Peak resident memory of this cycle in MiB, where measured (machine-dependent, so kept
    /// apart from the computed `values`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peak_memory_mib: Option<f64>,
    /// The linear solver of the Newton steps, where recorded (e.g. `direct LU (faer)`,
    /// `GMRES(50) + multigrid V(1,1) 4 levels`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linear_solver: Option<String>,
    /// Iterations of an iterative linear solver per Newton step (empty for a direct solver).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub linear_iterations: Vec<usize>,
}

impl RunRecord {
    /// A record with no cycles, started now (ISO 8601 UTC) by this version of the crate.
    pub fn new(benchmark: &str, parameters: Map<String, Value>) -> Self {
        RunRecord {
            benchmark: benchmark.to_string(),
            parameters,
            cycles: Vec::new(),
            started: now_iso8601(),
            eulerfsi_version: env!("CARGO_PKG_VERSION").to_string(),
        }
    }

    /// Reads a record written by [`RecordWriter`] (e.g. `DIR/record.json`).
    ///
    /// # Errors
    /// [`Error::Io`] if the file cannot be read, [`Error::Output`] if it is not a valid record.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        serde_json::from_str(&text)
            .map_err(|e| Error::Output(format!("{}: not a valid run record: {e}", path.display())))
    }

    /// The record as pretty-printed JSON.
    pub fn to_json_string(&self) -> Result<String> {
        serde_json::to_string_pretty(self)
            .map_err(|e| Error::Output(format!("cannot serialize the run record: {e}")))
    }
}

/// Keeps `DIR/record.json` up to date during a run. See the [module docs](self).
#[derive(Debug)]
pub struct RecordWriter {
    dir: PathBuf,
    record: RunRecord,
}

impl RecordWriter {
    /// Creates the output directory `dir` (with parents) if needed and writes an initial
    /// `DIR/record.json` with no cycles, which also proves that the directory is writable.
    /// An existing `record.json` is replaced.
    ///
    /// # Errors
    /// [`Error::Output`] naming the directory if it cannot be created or is not writable.
    pub fn create(
        dir: impl AsRef<Path>,
        benchmark: &str,
        parameters: Map<String, Value>,
    ) -> Result<Self> {
        let dir = dir.as_ref().to_path_buf();
        ensure_dir(&dir)?;
        let writer = RecordWriter {
            dir,
            record: RunRecord::new(benchmark, parameters),
        };
        writer.write().map_err(|e| {
            Error::Output(format!(
                "output directory `{}` is not writable: {e}",
                writer.dir.display()
            ))
        })?;
        Ok(writer)
    }

    /// Appends a completed cycle and rewrites `record.json` atomically.
    ///
    /// The cycle is kept in memory even if writing fails, so a later call can succeed.
    pub fn push_cycle(&mut self, cycle: CycleRecord) -> Result<()> {
        self.record.cycles.push(cycle);
        self.write()
    }

    /// Rewrites `record.json` atomically from the in-memory record (e.g. after changing it
    /// through [`RecordWriter::record_mut`]).
    pub fn write(&self) -> Result<()> {
        let json = self.record.to_json_string()?;
        write_atomic(&self.record_path(), json.as_bytes())
    }

    /// The record as written so far.
    pub fn record(&self) -> &RunRecord {
        &self.record
    }

    /// Mutable access to the record; call [`RecordWriter::write`] to persist changes.
    pub fn record_mut(&mut self) -> &mut RunRecord {
        &mut self.record
    }

    /// The output directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Path of the record file, `DIR/record.json`.
    pub fn record_path(&self) -> PathBuf {
        self.dir.join(RECORD_FILE)
    }
}

/// Appends rows (JSON objects) to `DIR/series.jsonl`, one per line, flushed after each line.
#[derive(Debug)]
pub struct SeriesWriter {
    path: PathBuf,
    out: BufWriter<File>,
    rows: usize,
}

impl SeriesWriter {
    /// Creates the directory if needed and starts a new, empty `DIR/series.jsonl`
    /// (truncating an existing one).
    ///
    /// # Errors
    /// [`Error::Output`] naming the path if the directory or file cannot be created.
    pub fn create(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        ensure_dir(dir)?;
        let path = dir.join(SERIES_FILE);
        let file = File::create(&path).map_err(|e| {
            Error::Output(format!(
                "cannot create time series `{}`: {e}",
                path.display()
            ))
        })?;
        Ok(SeriesWriter {
            path,
            out: BufWriter::new(file),
            rows: 0,
        })
    }

    /// Opens `DIR/series.jsonl` for appending (creating it if missing), to resume a run.
    ///
    /// If the last line is incomplete (the previous run was killed while writing it), that
    /// partial line is removed first. Use [`read_series`] to obtain the rows already there.
    pub fn append(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        ensure_dir(dir)?;
        let path = dir.join(SERIES_FILE);
        let err = |e: std::io::Error| {
            Error::Output(format!(
                "cannot append to time series `{}`: {e}",
                path.display()
            ))
        };
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(err)?;
        let mut content = Vec::new();
        file.read_to_end(&mut content).map_err(err)?;
        let keep = match content.iter().rposition(|&b| b == b'\n') {
            Some(i) => i + 1,
            None => 0,
        };
        if keep < content.len() {
            file.set_len(keep as u64).map_err(err)?;
        }
        file.seek(SeekFrom::Start(keep as u64)).map_err(err)?;
        let rows = content[..keep]
            .split(|&b| b == b'\n')
            .filter(|l| !l.iter().all(u8::is_ascii_whitespace))
            .count();
        Ok(SeriesWriter {
            path,
            out: BufWriter::new(file),
            rows,
        })
    }

    /// Writes one row, which must serialize to a JSON object, as a single line and flushes.
    /// Non-finite numbers in the row are written as `null`.
    ///
    /// # Errors
    /// [`Error::Output`] if the row does not serialize to an object; [`Error::Io`] if writing
    /// fails.
    pub fn write_row<T: Serialize + ?Sized>(&mut self, row: &T) -> Result<()> {
        let value = serde_json::to_value(row).map_err(|e| {
            Error::Output(format!(
                "{}: cannot serialize row: {e}",
                self.path.display()
            ))
        })?;
        if !value.is_object() {
            return Err(Error::Output(format!(
                "{}: a time-series row must be a JSON object, got `{value}`",
                self.path.display()
            )));
        }
        let mut line = value.to_string();
        line.push('\n');
        self.out
            .write_all(line.as_bytes())
            .map_err(|e| Error::io(&self.path, e))?;
        self.out.flush().map_err(|e| Error::io(&self.path, e))?;
        self.rows += 1;
        Ok(())
    }

    /// Number of rows in the file (including rows found by [`SeriesWriter::append`]).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Path of the series file, `DIR/series.jsonl`.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Reads a JSON-lines file written by [`SeriesWriter`]; blank lines are skipped.
///
/// An unparseable *last* line without a terminating newline (a row cut off by an
/// interrupted run) is ignored; any other malformed line is an error.
///
/// # Errors
/// [`Error::Io`] if the file cannot be read, [`Error::Output`] naming the line number if a
/// line is not valid JSON.
pub fn read_series(path: &Path) -> Result<Vec<Value>> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let mut reader = BufReader::new(file);
    let mut rows = Vec::new();
    let mut line = String::new();
    let mut number = 0;
    loop {
        line.clear();
        let n = reader
            .read_line(&mut line)
            .map_err(|e| Error::io(path, e))?;
        if n == 0 {
            break;
        }
        number += 1;
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<Value>(&line) {
            Ok(v) => rows.push(v),
            Err(_) if !line.ends_with('\n') => break, // truncated final row
            Err(e) => {
                return Err(Error::Output(format!(
                    "{}: line {number} is not valid JSON: {e}",
                    path.display()
                )));
            }
        }
    }
    Ok(rows)
}

/// Creates `dir` (with parents) or fails with a message naming it.
fn ensure_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| {
        Error::Output(format!(
            "cannot create output directory `{}`: {e}",
            dir.display()
        ))
    })?;
    if !dir.is_dir() {
        return Err(Error::Output(format!(
            "output path `{}` is not a directory",
            dir.display()
        )));
    }
    Ok(())
}

/// Writes `bytes` to a temporary file next to `path`, syncs it and renames it over `path`.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("record");
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

/// Current time as ISO 8601 UTC, e.g. `2025-03-01T12:00:00Z`.
fn now_iso8601() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    format_utc(secs)
}

/// Formats seconds since the Unix epoch as ISO 8601 UTC (proleptic Gregorian calendar).
fn format_utc(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Howard Hinnant's civil_from_days
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

/// `f64` that is written as `null` when not finite and read from `null` as NaN.
mod nullable_f64 {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        if x.is_finite() {
            s.serialize_f64(*x)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// Map of `f64` with the same convention as [`nullable_f64`].
mod nullable_f64_map {
    use serde::ser::SerializeMap;
    use serde::{Deserialize, Deserializer, Serializer};
    use std::collections::BTreeMap;

    pub fn serialize<S: Serializer>(m: &BTreeMap<String, f64>, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(m.len()))?;
        for (k, v) in m {
            map.serialize_entry(k, &v.is_finite().then_some(*v))?;
        }
        map.end()
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<BTreeMap<String, f64>, D::Error> {
        let m = BTreeMap::<String, Option<f64>>::deserialize(d)?;
        Ok(m.into_iter()
            .map(|(k, v)| (k, v.unwrap_or(f64::NAN)))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("eulerfsi_record_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn params() -> Map<String, Value> {
        match json!({"nu": 1e-3, "rho_f": 1000.0, "cycles": 4, "solver": "direct", "refine": [0.3, 0.03]})
        {
            Value::Object(m) => m,
            _ => unreachable!(),
        }
    }

    fn cycle(i: usize) -> CycleRecord {
        let mut c = CycleRecord {
            cycle: i,
            n_dofs: 1000 << (2 * i),
            n_cells: 100 << (2 * i),
            h_min: 0.1 / (1 << i) as f64,
            newton_iterations: 5 + i,
            ..Default::default()
        };
        c.times.insert("assemble".into(), 0.25 * i as f64);
        c.times.insert("solve".into(), 1.5);
        c.values
            .insert(keys::DRAG.into(), 14.29 + 0.01 / (i + 1) as f64);
        c.values.insert(keys::LIFT.into(), 1.119);
        c
    }

    /// Equal up to the last bit of the floats: without serde_json's `float_roundtrip` feature
    /// its parser may be off by one ulp.
    fn assert_close(a: &RunRecord, b: &RunRecord) {
        let close =
            |x: f64, y: f64| x == y || (x - y).abs() <= 4.0 * f64::EPSILON * x.abs().max(y.abs());
        assert_eq!(
            (&a.benchmark, &a.parameters, &a.started),
            (&b.benchmark, &b.parameters, &b.started)
        );
        assert_eq!(a.eulerfsi_version, b.eulerfsi_version);
        assert_eq!(a.cycles.len(), b.cycles.len());
        for (x, y) in a.cycles.iter().zip(&b.cycles) {
            assert_eq!(
                (x.cycle, x.n_dofs, x.n_cells, x.newton_iterations),
                (y.cycle, y.n_dofs, y.n_cells, y.newton_iterations)
            );
            assert!(close(x.h_min, y.h_min));
            for (m, n) in [(&x.times, &y.times), (&x.values, &y.values)] {
                assert!(m.keys().eq(n.keys()));
                assert!(
                    m.values().zip(n.values()).all(|(p, q)| close(*p, *q)),
                    "{m:?} vs {n:?}"
                );
            }
        }
    }

    #[test]
    fn round_trip_and_rewrite_after_each_cycle() {
        let dir = temp_dir("roundtrip").join("nested/out");
        let mut w = RecordWriter::create(&dir, "fsi1", params()).unwrap();
        assert!(dir.is_dir());
        let r0 = RunRecord::read(&w.record_path()).unwrap();
        assert_eq!(r0.cycles.len(), 0);
        assert_eq!(r0.benchmark, "fsi1");
        assert_eq!(r0.eulerfsi_version, env!("CARGO_PKG_VERSION"));
        assert_eq!(r0.started.len(), 20, "{}", r0.started);
        for i in 0..5 {
            w.push_cycle(cycle(i)).unwrap();
            // the file on disk is complete and parseable after every push
            let r = RunRecord::read(&w.record_path()).unwrap();
            assert_eq!(r.cycles.len(), i + 1);
            assert_close(&r, w.record());
        }
        let r = RunRecord::read(&w.record_path()).unwrap();
        assert_eq!(r.parameters, params());
        assert_close(&r, w.record());
        assert_eq!(r.cycles[3].n_dofs, cycle(3).n_dofs);
        // no temporary files left behind
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from(RECORD_FILE)]);
        std::fs::remove_dir_all(temp_dir("roundtrip")).ok();
    }

    #[test]
    fn non_finite_values_become_null() {
        let dir = temp_dir("nan");
        let mut w = RecordWriter::create(&dir, "turek", Map::new()).unwrap();
        let mut c = cycle(0);
        c.h_min = f64::INFINITY;
        c.values.insert(keys::EFFECTIVITY.into(), f64::NAN);
        c.times.insert("estimate".into(), f64::NEG_INFINITY);
        w.push_cycle(c).unwrap();
        let text = std::fs::read_to_string(w.record_path()).unwrap();
        assert!(!text.contains("NaN") && !text.contains("inf"), "{text}");
        let v: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["cycles"][0]["h_min"], Value::Null);
        assert_eq!(v["cycles"][0]["values"]["effectivity"], Value::Null);
        assert!((v["cycles"][0]["values"]["drag"].as_f64().unwrap() - 14.3).abs() < 1e-12);
        let r = RunRecord::read(&w.record_path()).unwrap();
        assert!(r.cycles[0].h_min.is_nan());
        assert!(r.cycles[0].values[keys::EFFECTIVITY].is_nan());
        assert!(r.cycles[0].times["estimate"].is_nan());
        assert_eq!(r.cycles[0].values[keys::LIFT], 1.119);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn atomic_rewrite_survives_stale_temp_file() {
        let dir = temp_dir("atomic");
        let mut w = RecordWriter::create(&dir, "fsi2", params()).unwrap();
        w.push_cycle(cycle(0)).unwrap();
        // A crashed writer may leave a half-written temp file; it must not matter.
        let tmp = dir.join(format!(".{RECORD_FILE}.tmp-{}", std::process::id()));
        std::fs::write(&tmp, "{\"benchmark\": \"trunc").unwrap();
        assert_eq!(RunRecord::read(&w.record_path()).unwrap().cycles.len(), 1);
        w.push_cycle(cycle(1)).unwrap();
        assert_eq!(RunRecord::read(&w.record_path()).unwrap().cycles.len(), 2);
        assert!(!tmp.exists());
        // A failing write leaves the previous complete file in place.
        std::fs::create_dir(&tmp).unwrap(); // temp path blocked by a directory
        assert!(w.push_cycle(cycle(2)).is_err());
        assert_eq!(RunRecord::read(&w.record_path()).unwrap().cycles.len(), 2);
        std::fs::remove_dir(&tmp).unwrap();
        w.write().unwrap();
        assert_eq!(RunRecord::read(&w.record_path()).unwrap().cycles.len(), 3);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn unwritable_directory_is_an_error_naming_the_path() {
        let base = temp_dir("unwritable");
        std::fs::create_dir_all(&base).unwrap();
        let file = base.join("plain_file");
        std::fs::write(&file, "x").unwrap();
        let bad = file.join("out");
        let e = RecordWriter::create(&bad, "fsi1", params()).unwrap_err();
        match &e {
            Error::Output(m) => assert!(m.contains(&bad.display().to_string()), "{m}"),
            other => panic!("unexpected {other:?}"),
        }
        assert!(SeriesWriter::create(&bad).is_err());
        assert!(SeriesWriter::append(&bad).is_err());
        // the regular file itself is not a directory either
        assert!(RecordWriter::create(&file, "fsi1", Map::new()).is_err());
        std::fs::remove_dir_all(&base).ok();
    }

    #[test]
    fn series_write_read_and_resume() {
        let dir = temp_dir("series");
        let mut s = SeriesWriter::create(&dir).unwrap();
        for k in 0..3 {
            s.write_row(&json!({"t": 0.01 * k as f64, "drag": 14.0 + k as f64, "lift": f64::NAN}))
                .unwrap();
        }
        #[derive(Serialize)]
        struct Row {
            t: f64,
            uy_a: f64,
        }
        s.write_row(&Row {
            t: 0.03,
            uy_a: f64::INFINITY,
        })
        .unwrap();
        assert!(s.write_row(&json!([1, 2])).is_err());
        assert_eq!(s.rows(), 4);
        drop(s);
        let path = dir.join(SERIES_FILE);
        // every line is already on disk and parseable
        let rows = read_series(&path).unwrap();
        assert_eq!(rows.len(), 4);
        assert_eq!(rows[1]["drag"], json!(15.0));
        assert_eq!(rows[1]["lift"], Value::Null);
        assert_eq!(rows[3]["uy_a"], Value::Null);

        // simulate a run killed in the middle of a line, then resume
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(b"{\"t\": 0.04, \"dr").unwrap();
        drop(f);
        assert_eq!(read_series(&path).unwrap().len(), 4);
        let mut s = SeriesWriter::append(&dir).unwrap();
        assert_eq!(s.rows(), 4);
        s.write_row(&json!({"t": 0.04, "drag": 18.0})).unwrap();
        let rows = read_series(&path).unwrap();
        assert_eq!(rows.len(), 5);
        assert_eq!(rows[4]["t"], json!(0.04));

        // a malformed line in the middle is an error naming the line
        std::fs::write(&path, "{\"t\":1}\nnot json\n{\"t\":2}\n").unwrap();
        let e = read_series(&path).unwrap_err();
        assert!(
            matches!(&e, Error::Output(m) if m.contains("line 2")),
            "{e}"
        );
        assert!(matches!(
            read_series(&dir.join("missing.jsonl")),
            Err(Error::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn utc_formatting() {
        assert_eq!(format_utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(format_utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(format_utc(1_700_000_000), "2023-11-14T22:13:20Z");
    }
}
