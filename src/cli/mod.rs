//! The `eulerfsi` command line: parsing, configuration files, validation, progress and the
//! closing summary. The numerics live in the library; this module only turns what a user typed
//! into library calls and library results into files and a screen of text.
//!
//! # Layout
//! * [`Cli`] holds the global options ([`GlobalArgs`]) and one [`Benchmark`] subcommand.
//! * Each benchmark has its own module with an `Args` struct (clap + serde, one field per long
//!   flag) that implements [`BenchmarkCommand`]. Adding a benchmark is one [`Benchmark`] variant,
//!   one match arm in [`Benchmark::execute`] and the module with its `run` function.
//! * [`config`] merges a TOML or JSON file under the command line: a key is a long flag name
//!   without the dashes, a flag given on the command line wins over the file, an unknown key is
//!   an error.
//!
//! # Order of events
//! parse → merge the config file → validate every parameter → build the thread pool → create
//! the output directory → compute. Everything a user can get wrong is therefore reported before
//! the first matrix is assembled.
//!
//! # Exit codes
//! `0` success; `2` usage, configuration, parameter and file errors (clap's own code for usage
//! errors); `1` numerical failures (Newton, linear solver). Errors are printed as
//! `error: <message>` on stderr.

pub mod ball;
pub mod config;
pub mod csm1;
pub mod dfg;
pub mod fsi1;
pub mod progress;
pub mod summary;

use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{ArgMatches, CommandFactory, FromArgMatches, Parser, Subcommand};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use eulerfsi::error::Error;

/// Exit code of usage, configuration, parameter and file errors.
pub const EXIT_USAGE: u8 = 2;
/// Exit code of numerical failures.
pub const EXIT_NUMERICAL: u8 = 1;

/// Fully Eulerian fluid-structure interaction: finite element benchmark runs.
///
/// Every run writes DIR/record.json (all parameters and one entry per mesh), VTU files for
/// ParaView and PNG convergence plots into the output directory, and prints a summary.
#[derive(Debug, Parser)]
#[command(
    name = "eulerfsi",
    version,
    arg_required_else_help = true,
    after_help = "Examples:\n  \
        eulerfsi dfg --refinements 1 --cycles 4\n  \
        eulerfsi --output runs/q2 dfg --element q2 --cycles 3\n  \
        eulerfsi --config dfg.toml dfg --cycles 2\n  \
        eulerfsi csm1 --gravity 2 --element q2 --level 4\n  \
        eulerfsi fsi1 --adaptive dwr --cycles 6 --refinements 2\n  \
        eulerfsi --output runs/ball ball --refinements 4 --t-end 1.5\n\n\
        Run `eulerfsi <BENCHMARK> --help` for the options of a benchmark.\n\n\
        Exit codes: 0 success; 2 a usage, parameter, config or file error (reported before any \
        computation); 1 a Newton or linear-solver failure (residual history printed, files \
        written so far kept).\n\
        A problem whose direct LU would not fit in the machine's memory (MemTotal) is refused \
        before it starts; EULERFSI_MEMORY=<bytes> sets the memory to check against."
)]
pub struct Cli {
    /// Options shared by all benchmarks.
    #[command(flatten)]
    pub global: GlobalArgs,
    /// The benchmark to run.
    #[command(subcommand)]
    pub benchmark: Benchmark,
}

/// Options shared by all benchmarks. Field names are the long flags and the config-file keys.
#[derive(Clone, Debug, Default, clap::Args, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
#[command(next_help_heading = "Global options")]
pub struct GlobalArgs {
    /// Output directory for record.json, VTU and PNG files; created with its parents if
    /// missing. [default: output/<BENCHMARK>]
    #[arg(long, global = true, value_name = "DIR")]
    pub output: Option<PathBuf>,
    /// Number of worker threads for assembly and solvers (at least 1). Results do not depend
    /// on it. [default: number of cores]
    #[arg(long, global = true, value_name = "N")]
    pub threads: Option<usize>,
    /// Print nothing but errors: no progress, no summary (the results are in
    /// DIR/record.json).
    #[arg(long, global = true)]
    pub quiet: bool,
    /// Read options from a TOML (.toml) or JSON (.json) file. Keys are the long option names
    /// without the leading dashes (`rho-f = 1.0`, `element = "q2"`, `no-vtu = true`); options
    /// given on the command line override the file; unknown keys are an error.
    #[arg(long, global = true, value_name = "FILE")]
    #[serde(skip)]
    pub config: Option<PathBuf>,
}

/// The benchmarks.
#[derive(Debug, Subcommand)]
pub enum Benchmark {
    /// DFG 2D-1: stationary flow around a cylinder at Re = 20 (Schäfer & Turek 1996), on a
    /// sequence of uniformly refined meshes; drag, lift and pressure difference against the
    /// reference values.
    Dfg(dfg::DfgArgs),
    /// csm-1 (Turek & Hron): the elastic bar bends under gravity with the fluid at rest;
    /// stationary tip deformation u(A) for one or more gravities (seed Table 6.1), the mesh
    /// following the interface.
    Csm1(csm1::Csm1Args),
    /// fsi-1 (Turek & Hron): stationary flow around the cylinder with the elastic bar,
    /// monolithic Fully Eulerian; drag and lift as residual and boundary integral, u(A), on a
    /// sequence of uniform or obstacle-refined meshes (seed Table 6.2, Fig. 6.3).
    Fsi1(fsi1::Fsi1Args),
    /// The falling elastic ball that touches the bottom and bounces (seed §6.6.3): time
    /// series of mass, volume, mean velocity, wall stress and gap.
    Ball(ball::BallArgs),
}

/// What every benchmark's options provide: a name, validation, and the run itself.
///
/// The implementing type is also the schema of the config file: it is serialized to a JSON
/// map (kebab-case keys equal to the long flags), overlaid with the file and deserialized back.
pub trait BenchmarkCommand: Clone + Serialize + DeserializeOwned {
    /// Subcommand name, also the `benchmark` of the record and the default output folder.
    const NAME: &'static str;
    /// Checks every parameter, without touching the file system or starting a computation.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the first bad option.
    fn validate(&self) -> eulerfsi::Result<()>;
    /// Runs the benchmark.
    ///
    /// # Errors
    /// Output, Newton and linear solver errors.
    fn run(&self, ctx: &RunContext) -> Result<(), CliError>;
}

/// What a benchmark run needs besides its own options.
#[derive(Debug)]
pub struct RunContext {
    /// Output directory (resolved default).
    pub output: PathBuf,
    /// No progress, no summary.
    pub quiet: bool,
    /// The global options as used (output, threads), for the record's parameters.
    pub global_parameters: Map<String, Value>,
}

impl RunContext {
    /// The record's parameter map: the global options as used followed by the benchmark's.
    pub fn parameters<T: Serialize>(&self, args: &T) -> Map<String, Value> {
        let mut map = self.global_parameters.clone();
        if let Ok(Value::Object(m)) = serde_json::to_value(args) {
            map.extend(m);
        }
        map
    }
}

/// How a run ends when it does not succeed.
#[derive(Debug)]
pub enum CliError {
    /// A usage error, `--help` or `--version`: clap formats and prints it and chooses the
    /// exit code (0 for help and version, 2 for usage errors).
    Usage(clap::Error),
    /// A failure reported by the library, with an optional note for the user (e.g. which
    /// files were kept).
    Run {
        /// What went wrong.
        error: Error,
        /// Printed as `note: ...` after the error.
        note: Option<String>,
    },
}

impl From<Error> for CliError {
    fn from(error: Error) -> Self {
        CliError::Run { error, note: None }
    }
}

impl CliError {
    /// `1` for numerical failures, `2` for everything the user can fix by changing the input,
    /// clap's code for usage errors.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Usage(e) => u8::try_from(e.exit_code()).unwrap_or(EXIT_USAGE),
            CliError::Run { error, .. } => match error {
                Error::NewtonFailed { .. } | Error::LinearSolver { .. } => EXIT_NUMERICAL,
                _ => EXIT_USAGE,
            },
        }
    }

    /// Prints the error to stderr (`error: ...`, then `note: ...`); clap prints its own.
    pub fn print(&self) {
        match self {
            CliError::Usage(e) => {
                let _ = e.print();
            }
            CliError::Run { error, note } => {
                let mut err = std::io::stderr().lock();
                let _ = match error {
                    // The residual history on its own line, to a readable precision.
                    // A failed time step: the reason holds the failed Newton solve with its
                    // own residual history.
                    Error::NewtonFailed {
                        iterations: 0,
                        reason,
                        history,
                    } if history.is_empty() => writeln!(err, "error: {reason}"),
                    Error::NewtonFailed {
                        iterations: 0,
                        reason,
                        history,
                    } => {
                        let last = &history[history.len().saturating_sub(8)..];
                        let h: Vec<String> = last.iter().map(|r| format!("{r:.3e}")).collect();
                        writeln!(
                            err,
                            "error: {reason}\n  rate of change |dU|/k of the last {} accepted \
                             step(s) of {}: {}",
                            last.len(),
                            history.len(),
                            h.join(", ")
                        )
                    }
                    Error::NewtonFailed {
                        iterations,
                        reason,
                        history,
                    } => {
                        let h: Vec<String> = history.iter().map(|r| format!("{r:.3e}")).collect();
                        writeln!(
                            err,
                            "error: Newton did not converge after {iterations} iteration(s): \
                             {reason}\n  residual history: {}",
                            h.join(" -> ")
                        )
                    }
                    _ => writeln!(err, "error: {error}"),
                };
                if let Some(note) = note {
                    let _ = writeln!(err, "note: {note}");
                }
            }
        }
    }
}

impl Benchmark {
    /// Merges the config file into the options, validates and runs.
    fn execute(
        &self,
        global: GlobalArgs,
        matches: &ArgMatches,
        file: Option<(PathBuf, Map<String, Value>)>,
    ) -> Result<(), CliError> {
        let sub = matches.subcommand().map(|(_, m)| m);
        match self {
            Benchmark::Dfg(args) => execute(args, global, matches, sub, file),
            Benchmark::Csm1(args) => execute(args, global, matches, sub, file),
            Benchmark::Fsi1(args) => execute(args, global, matches, sub, file),
            Benchmark::Ball(args) => execute(args, global, matches, sub, file),
        }
    }
}

/// The part of a run shared by all benchmarks: config merge, validation, thread pool, run.
fn execute<T: BenchmarkCommand>(
    args: &T,
    global: GlobalArgs,
    matches: &ArgMatches,
    sub: Option<&ArgMatches>,
    file: Option<(PathBuf, Map<String, Value>)>,
) -> Result<(), CliError> {
    let all: Vec<&ArgMatches> = std::iter::once(matches).chain(sub).collect();
    let (mut global, args) = match file {
        None => (global, args.clone()),
        Some((path, mut map)) => {
            let global = config::overlay(&global, &all, &mut map, &path)?;
            let args: T = config::overlay(args, &all, &mut map, &path)?;
            config::reject_unknown(
                &map,
                &path,
                &[config::keys(&global)?, config::keys(&args)?].concat(),
            )?;
            (global, args)
        }
    };
    global.config = None;
    match global.threads {
        Some(0) => return Err(invalid("threads", "must be at least 1".into()).into()),
        Some(n) if n > MAX_THREADS => {
            return Err(invalid(
                "threads",
                format!("at most {MAX_THREADS} worker threads, got {n}"),
            )
            .into())
        }
        _ => {}
    }
    args.validate()?;
    if let Some(n) = global.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| Error::InvalidParameter {
                name: "threads".into(),
                reason: format!("cannot start {n} threads: {e}"),
            })?;
    }
    global.threads = Some(rayon::current_num_threads());
    let output = global
        .output
        .clone()
        .unwrap_or_else(|| Path::new("output").join(T::NAME));
    global.output = Some(output.clone());
    let mut global_parameters = match serde_json::to_value(&global).map_err(internal)? {
        Value::Object(m) => m,
        _ => Map::new(),
    };
    global_parameters.remove("quiet");
    let ctx = RunContext {
        output,
        quiet: global.quiet,
        global_parameters,
    };
    args.run(&ctx)
}

/// The error naming option `name` (without dashes) and what is wrong with its value.
pub(crate) fn invalid(name: &str, reason: String) -> Error {
    Error::InvalidParameter {
        name: name.into(),
        reason,
    }
}

/// Largest `--threads` accepted (each worker thread reserves its own stack).
pub const MAX_THREADS: usize = 1024;

/// Bytes per unknown a sparse direct LU of a 2D three-field (velocity, pressure) system needs,
/// factors and workspace: about 3e6 unknowns fill 24 GB.
pub const LU_BYTES_PER_DOF_FLUID: f64 = 8.0e3;
/// Bytes per unknown of the five-field FSI systems (velocity, pressure, deformation): the LU of
/// 550k unknowns was killed at 23.7 GB on a 24 GB machine, 136k unknowns fit; 60 KB per unknown
/// puts the limit at 400k on 24 GB.
pub const LU_BYTES_PER_DOF_FSI: f64 = 6.0e4;
/// Bytes per unknown of the five-field FSI systems with the multifrontal LU under nested
/// dissection: measured peaks (whole process) of fsi-1 runs 8.9 KB per unknown at 33,280
/// unknowns (295 MB), 10.7 KB at 517,120 (5.5 GB), 10.8 KB at 599,680, 12.3 KB at 772,640
/// (9.5 GB, graded mesh); 20 KB leaves a margin of 1.6.
pub const LU_BYTES_PER_DOF_FSI_MULTIFRONTAL: f64 = 2.0e4;

/// Environment variable that overrides the machine's memory (in bytes) for the check of
/// [`check_memory`] (for tests and for running on a share of a larger machine).
pub const MEMORY_ENV: &str = "EULERFSI_MEMORY";

/// The memory of the machine in bytes: `EULERFSI_MEMORY` if set, else `MemTotal` of
/// `/proc/meminfo`; `None` if neither can be read (then no memory check is made).
pub fn machine_memory() -> Option<f64> {
    if let Some(v) = std::env::var(MEMORY_ENV)
        .ok()
        .and_then(|v| v.trim().parse::<f64>().ok())
        .filter(|v| v.is_finite() && *v > 0.0)
    {
        return Some(v);
    }
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

/// Refuses a run whose largest system (about `n_dofs` unknowns, `bytes_per_dof` for its direct
/// LU) does not fit in the machine's memory. `option` names what the user can lower, `what`
/// says which mesh is meant, `hint` what to do.
///
/// # Errors
/// [`Error::InvalidParameter`] naming `option`, the estimate and the memory.
pub(crate) fn check_memory(
    option: &str,
    what: &str,
    n_dofs: f64,
    bytes_per_dof: f64,
    hint: &str,
) -> eulerfsi::Result<()> {
    let Some(memory) = machine_memory() else {
        return Ok(());
    };
    let need = n_dofs * bytes_per_dof;
    if need <= memory {
        return Ok(());
    }
    let gb = |b: f64| format!("{:.1} GB", b / 1e9);
    Err(invalid(
        option,
        format!(
            "{what} has about {n_dofs:.3e} unknowns; its direct LU needs about {}, more than \
             the {} of this machine; {hint}",
            gb(need),
            gb(memory)
        ),
    ))
}

/// A number as a user would type it: plain for moderate sizes, in exponent form otherwise
/// (`1e-300`, not three hundred zeros).
pub(crate) fn num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e15).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// `v` must be finite and positive.
pub(crate) fn positive(name: &str, v: f64) -> eulerfsi::Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(
            name,
            format!("must be finite and positive, got {}", num(v)),
        ))
    }
}

/// `v` must be finite and non-negative.
pub(crate) fn non_negative(name: &str, v: f64) -> eulerfsi::Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(
            name,
            format!("must be finite and >= 0, got {}", num(v)),
        ))
    }
}

/// `v` must be at least `min` (a time step below which the time terms lose all precision).
pub(crate) fn at_least(name: &str, v: f64, min: f64) -> eulerfsi::Result<()> {
    if v >= min {
        Ok(())
    } else {
        Err(invalid(
            name,
            format!("must be at least {} s, got {}", num(min), num(v)),
        ))
    }
}

/// Smallest time step accepted (s).
pub const MIN_DT: f64 = 1e-9;

/// Largest `--cycles` accepted.
pub const MAX_CYCLES: usize = 100;

fn internal(e: serde_json::Error) -> Error {
    Error::Config(format!("internal: cannot convert the options: {e}"))
}

/// Parses `args` (the first one is the program name) and runs.
///
/// # Errors
/// Every failure, with its exit code; clap's usage errors and `--help` are printed here.
pub fn run<I, A>(args: I) -> Result<(), CliError>
where
    I: IntoIterator<Item = A>,
    A: Into<OsString> + Clone,
{
    let matches = Cli::command()
        .try_get_matches_from(args)
        .map_err(CliError::Usage)?;
    let cli = Cli::from_arg_matches(&matches).map_err(CliError::Usage)?;
    let file = match &cli.global.config {
        Some(path) => Some((path.clone(), config::load(path)?)),
        None => None,
    };
    cli.benchmark.execute(cli.global, &matches, file)
}

/// The program: runs with the process arguments, prints errors, returns the exit code.
pub fn main() -> ExitCode {
    match run(std::env::args_os()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            e.print();
            ExitCode::from(e.exit_code())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every option of every subcommand explains itself: a help text, and a default (shown by
    /// clap, or named in the text) unless it is a switch or a list that may be empty; every
    /// option of the public contract exists where it applies.
    #[test]
    fn every_option_has_help_and_a_default() {
        let cmd = Cli::command();
        for sub in cmd.get_subcommands() {
            for arg in sub.get_arguments() {
                let Some(long) = arg.get_long() else { continue };
                if long == "help" {
                    continue;
                }
                let help = arg.get_help().map(|h| h.to_string()).unwrap_or_default();
                assert!(help.len() > 10, "{} --{long}: no help text", sub.get_name());
                let takes_value = arg.get_num_args().is_some_and(|n| n.takes_values());
                let switch = !takes_value
                    || matches!(
                        arg.get_action(),
                        clap::ArgAction::SetTrue | clap::ArgAction::SetFalse
                    );
                let has_default = !arg.get_default_values().is_empty()
                    || help.contains("default")
                    || long == "cylinder-radii";
                assert!(
                    switch || has_default,
                    "{} --{long}: no default",
                    sub.get_name()
                );
            }
        }
        let contract: [(&str, &[&str]); 4] = [
            (
                "dfg",
                &[
                    "rho-f",
                    "viscosity",
                    "inflow",
                    "element",
                    "refinements",
                    "adaptive",
                    "cycles",
                    "max-dofs",
                ],
            ),
            (
                "csm1",
                &[
                    "rho-f",
                    "viscosity",
                    "rho-s",
                    "mu-s",
                    "lambda-s",
                    "gravity",
                    "element",
                    "refinements",
                    "adaptive",
                    "dt",
                    "t-end",
                    "cut-depth",
                    "newton-tol",
                ],
            ),
            (
                "fsi1",
                &[
                    "rho-f",
                    "viscosity",
                    "rho-s",
                    "mu-s",
                    "lambda-s",
                    "gravity",
                    "inflow",
                    "element",
                    "refinements",
                    "adaptive",
                    "cycles",
                    "max-dofs",
                    "cut-depth",
                    "newton-tol",
                ],
            ),
            (
                "ball",
                &[
                    "rho-f",
                    "viscosity",
                    "rho-s",
                    "mu-s",
                    "lambda-s",
                    "gravity",
                    "refinements",
                    "adaptive",
                    "dt",
                    "t-end",
                    "cut-depth",
                    "newton-tol",
                ],
            ),
        ];
        for (name, flags) in contract {
            let sub = cmd.find_subcommand(name).unwrap();
            for f in flags {
                assert!(
                    sub.get_arguments().any(|a| a.get_long() == Some(f)),
                    "{name} has no --{f}"
                );
            }
        }
    }

    /// The config file of every subcommand: each key is a long flag whose clap id is the key
    /// with `_` for `-` (what [`config::is_on_command_line`] relies on).
    #[test]
    fn every_config_key_of_every_subcommand_is_a_long_flag() {
        let cmd = Cli::command();
        for name in ["dfg", "csm1", "fsi1", "ball"] {
            let m = Cli::command()
                .try_get_matches_from(["eulerfsi", name])
                .unwrap();
            let keys = match Cli::from_arg_matches(&m).unwrap().benchmark {
                Benchmark::Dfg(a) => config::keys(&a),
                Benchmark::Csm1(a) => config::keys(&a),
                Benchmark::Fsi1(a) => config::keys(&a),
                Benchmark::Ball(a) => config::keys(&a),
            }
            .unwrap();
            let sub = cmd.find_subcommand(name).unwrap();
            for k in keys {
                let arg = sub
                    .get_arguments()
                    .find(|a| a.get_long() == Some(k.as_str()))
                    .unwrap_or_else(|| panic!("{name}: key `{k}` is no flag"));
                assert_eq!(arg.get_id().as_str(), k.replace('-', "_"));
            }
        }
    }

    #[test]
    fn numbers_in_messages_are_short() {
        assert_eq!(num(1e-300), "1e-300");
        assert_eq!(num(0.05), "0.05");
        assert_eq!(num(2e20), "2e20");
        assert_eq!(num(f64::NAN), "NaN");
    }
}
