//! `eulerfsi csm1`: the Turek–Hron csm-1 benchmark (seed §6.6.1, Table 6.1) in the Fully
//! Eulerian formulation: the bar bends under gravity with the fluid at rest, the mesh follows the
//! interface, and the stationary limit of a pseudo-time path is reported
//! ([`eulerfsi::problems::csm::solve_pseudo_time`]).
//!
//! Output in the directory of `--output`: `record.json` (every option and one cycle per gravity
//! with `ux_a`, `uy_a`, rewritten after each), `csm1_g{g}_steps.jsonl` (one JSON line per time
//! step, written as the steps are computed), `csm1_g{g}.vtu` and the pictures
//! `csm1_g{g}_bar.png`, `csm1_g{g}_tip.png` (solid / fluid / cut cells, deformed bar).

use std::io::Write;
use std::path::Path;

use clap::ValueEnum;
use serde::{Deserialize, Serialize};

use eulerfsi::error::Error;
use eulerfsi::output::record::{keys, CycleRecord, RecordWriter, RECORD_FILE};
use eulerfsi::problems::csm::{self, CsmParams, CsmResult};
use eulerfsi::problems::csm_dwr::{self, CsmDwrCycle, CsmDwrSettings, TipComponent};

use super::dfg::Element;
use super::progress::Progress;
use super::summary::{seconds, with_error, Table};
use super::{
    at_least, check_memory, invalid, non_negative, num, positive, BenchmarkCommand, CliError,
    RunContext, LU_BYTES_PER_DOF_FSI, MAX_CYCLES, MIN_DT,
};

/// How the mesh is adapted (csm-1 always follows the interface).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CsmAdaptive {
    /// Refine the cells in, on and near the solid to `--level`, rebuilt as the bar moves.
    Interface,
    /// Goal-oriented: from the `interface` mesh of `--level`, refine the patches the DWR
    /// estimator of the tip value (`--goal`) marks, and every cut cell, for `--cycles` meshes
    /// or up to `--max-dofs`; records `estimate` and `effectivity` per cycle (Q1 only, one
    /// gravity).
    Dwr,
}

/// The goal of `--adaptive dwr`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CsmGoal {
    /// u_x(A), the horizontal tip deformation.
    Ux,
    /// u_y(A), the vertical tip deformation.
    Uy,
}

impl From<CsmGoal> for TipComponent {
    fn from(g: CsmGoal) -> Self {
        match g {
            CsmGoal::Ux => TipComponent::Ux,
            CsmGoal::Uy => TipComponent::Uy,
        }
    }
}

/// Default of `--max-dofs` for `--adaptive dwr` (about 3 GB for the direct LU).
pub const DWR_MAX_DOFS: usize = 50_000;

/// Options of `eulerfsi csm1`. The field names are the long flags and the config-file keys.
#[derive(Clone, Debug, PartialEq, clap::Args, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
#[command(
    after_help = "Reference values u(A) in 1e-3 m (BENCHMARKS §2.1): g = 2: \
    (-7.187, -66.10) Turek & Hron; g = 4: (-25.33, -122.30) Wick; g = 8: (-66.857, -192.35) \
    the seed's finest Eulerian mesh.\n\nExample (Table 6.1 analogue, Q2 on level 4, about 10 \
    minutes per gravity):\n  eulerfsi --output runs/csm1 csm1 --gravity 2,4 --element q2 \
    --level 4 --ramp-time 5"
)]
pub struct Csm1Args {
    /// Gravities g_s in m/s² (comma separated, each >= 0), acting in -y on the solid only;
    /// one run per value.
    #[arg(
        long,
        value_name = "G1,G2,...",
        value_delimiter = ',',
        default_value = "2",
        allow_hyphen_values = true
    )]
    pub gravity: Vec<f64>,
    /// Fluid density ρ_f in kg/m³ (finite, > 0).
    #[arg(long, value_name = "KG/M3", default_value_t = defaults().fsi.rho_f, allow_hyphen_values = true)]
    pub rho_f: f64,
    /// Kinematic fluid viscosity ν_f in m²/s (finite, > 0).
    #[arg(long, value_name = "M2/S", default_value_t = defaults().fsi.nu_f, allow_hyphen_values = true)]
    pub viscosity: f64,
    /// Reference solid density ρ̂_s in kg/m³ (finite, > 0).
    #[arg(long, value_name = "KG/M3", default_value_t = defaults().fsi.rho_s, allow_hyphen_values = true)]
    pub rho_s: f64,
    /// Shear modulus μ_s in Pa (finite, > 0).
    #[arg(long, value_name = "PA", default_value_t = defaults().fsi.mu_s, allow_hyphen_values = true)]
    pub mu_s: f64,
    /// First Lamé parameter λ_s in Pa (> -μ_s).
    #[arg(long, value_name = "PA", default_value_t = defaults().fsi.lambda_s, allow_hyphen_values = true)]
    pub lambda_s: f64,
    /// Finite element for all five fields (q2: biquadratic on patches, same nodes as q1; much
    /// more accurate for the bending bar).
    #[arg(long, value_enum, default_value_t = Element::Q2)]
    pub element: Element,
    /// Uniform refinements of the coarse mesh (>= 1).
    #[arg(long, value_name = "N", default_value_t = defaults().n_global, allow_hyphen_values = true)]
    pub refinements: u8,
    /// Level of the cells in and around the bar (coarse cells there are 0.1 m wide, so level
    /// L cells are 0.1/2^L wide; between --refinements and 12, and the mesh must fit in this
    /// machine's memory: about 500·2^L unknowns at 60 KB each for the direct LU).
    #[arg(
        long,
        value_name = "L",
        default_value_t = 4,
        allow_hyphen_values = true
    )]
    pub level: u8,
    /// Mesh adaptation.
    #[arg(long, value_enum, value_name = "STRATEGY", default_value_t = CsmAdaptive::Interface)]
    pub adaptive: CsmAdaptive,
    /// With `--adaptive dwr`: the goal functional, u_y(A) or u_x(A) of the material point
    /// A = (0.6, 0.2) at its current position x_A (x_A - u(x_A) = A).
    #[arg(long, value_enum, value_name = "GOAL", default_value_t = CsmGoal::Uy)]
    pub goal: CsmGoal,
    /// With `--adaptive dwr`: number of meshes (1 to 100); the loop stops before a mesh
    /// larger than --max-dofs.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 4,
        allow_hyphen_values = true
    )]
    pub cycles: usize,
    /// With `--adaptive dwr`: largest number of unknowns of a mesh (at least the first mesh's;
    /// the direct LU needs about 60 KB per unknown, and the largest mesh must fit in this
    /// machine's memory).
    #[arg(long, value_name = "N", default_value_t = DWR_MAX_DOFS, allow_hyphen_values = true)]
    pub max_dofs: usize,
    /// Width of the refined band around the interface, in level-L cell diameters (>= 0).
    #[arg(long, value_name = "CELLS", default_value_t = defaults().band, allow_hyphen_values = true)]
    pub band: f64,
    /// Depth k of the cut-cell quadrature (0 to 6): 2^k × 2^k sub-squares per cut cell.
    #[arg(long, value_name = "K", default_value_t = defaults().fsi.cut_depth, allow_hyphen_values = true)]
    pub cut_depth: u32,
    /// Weight α_u of the harmonic extension of the deformation into the fluid (dimensionless,
    /// > 0).
    #[arg(long, value_name = "A", default_value_t = defaults().fsi.alpha_u, allow_hyphen_values = true)]
    pub alpha_u: f64,
    /// Weight α_p of the pressure extension into the solid (dimensionless, > 0).
    #[arg(long, value_name = "A", default_value_t = defaults().fsi.alpha_p, allow_hyphen_values = true)]
    pub alpha_p: f64,
    /// Row scale s_d of the deformation equation in the solid, in Pa/m² (> 0; the default is
    /// μ_s / 0.02² for the default μ_s).
    #[arg(long, value_name = "S", default_value_t = defaults().fsi.deformation_scale, allow_hyphen_values = true)]
    pub deformation_scale: f64,
    /// Gravity ramp g(t) = g·min(1, t/T) of the pseudo-time path, in s (>= 0; use 5 on
    /// level 4 and finer, 10 for g = 8: a faster load overshoots dynamically).
    #[arg(
        long,
        value_name = "S",
        default_value_t = 5.0,
        allow_hyphen_values = true
    )]
    pub ramp_time: f64,
    /// First time step in s (at least 1e-9).
    #[arg(long, value_name = "S", default_value_t = defaults().pseudo_time.settings.k0, allow_hyphen_values = true)]
    pub dt: f64,
    /// Largest time step in s (>= --dt).
    #[arg(long, value_name = "S", default_value_t = defaults().pseudo_time.settings.k_max, allow_hyphen_values = true)]
    pub dt_max: f64,
    /// Smallest time step in s before the run gives up (1e-9 to --dt).
    #[arg(long, value_name = "S", default_value_t = defaults().pseudo_time.settings.k_min, allow_hyphen_values = true)]
    pub dt_min: f64,
    /// End of the pseudo-time path in s if the stationary test is not met before (> 0).
    #[arg(long, value_name = "S", default_value_t = defaults().pseudo_time.settings.t_end, allow_hyphen_values = true)]
    pub t_end: f64,
    /// Largest number of time steps (>= 1).
    #[arg(long, value_name = "N", default_value_t = defaults().pseudo_time.settings.max_steps, allow_hyphen_values = true)]
    pub max_steps: usize,
    /// Largest motion of the solid per time step, in smallest cell diameters (> 0).
    #[arg(long, value_name = "CELLS", default_value_t = defaults().pseudo_time.max_move_cells, allow_hyphen_values = true)]
    pub max_move: f64,
    /// Rebuild the mesh around the interface every N steps (>= 1).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 2,
        allow_hyphen_values = true
    )]
    pub remesh_every: usize,
    /// Stationary when the solid's nodes move slower than this, in m/s (> 0).
    #[arg(long, value_name = "M/S", default_value_t = defaults().pseudo_time.settings.stationary_tol, allow_hyphen_values = true)]
    pub stationary_tol: f64,
    /// Newton stops at this absolute (Euclidean) residual norm (> 0) ...
    #[arg(long, value_name = "TOL", default_value_t = defaults().newton.abs_tol, allow_hyphen_values = true)]
    pub newton_tol: f64,
    /// ... or at this times the first residual (>= 0).
    #[arg(long, value_name = "TOL", default_value_t = defaults().newton.rel_tol, allow_hyphen_values = true)]
    pub newton_rel_tol: f64,
    /// Maximum Newton iterations per time step (>= 1).
    #[arg(long, value_name = "N", default_value_t = defaults().newton.max_iterations, allow_hyphen_values = true)]
    pub newton_max_iter: usize,
    /// Reuse each pseudo-time step's first LU factorization as the GMRES preconditioner of
    /// its later Newton matrices (same solution to the Newton tolerance, fewer factorizations).
    #[arg(long)]
    pub lagged_lu: bool,
    /// Do not write the VTU file and pictures.
    #[arg(long)]
    pub no_vtu: bool,
}

fn defaults() -> CsmParams {
    CsmParams::default()
}

impl Csm1Args {
    /// The library's parameters for gravity `g`.
    pub fn params(&self, g: f64) -> CsmParams {
        let mut p = defaults();
        p.gravity = g;
        p.element = self.element.into();
        p.n_global = self.refinements;
        p.target_level = self.level;
        p.band = self.band;
        let f = &mut p.fsi;
        f.rho_f = self.rho_f;
        f.nu_f = self.viscosity;
        f.rho_s = self.rho_s;
        f.mu_s = self.mu_s;
        f.lambda_s = self.lambda_s;
        f.gravity = g;
        f.cut_depth = self.cut_depth;
        f.alpha_u = self.alpha_u;
        f.alpha_p = self.alpha_p;
        f.deformation_scale = self.deformation_scale;
        p.newton.abs_tol = self.newton_tol;
        p.newton.rel_tol = self.newton_rel_tol;
        p.newton.max_iterations = self.newton_max_iter;
        let pt = &mut p.pseudo_time;
        pt.ramp_time = self.ramp_time;
        pt.max_move_cells = self.max_move;
        pt.remesh_every = self.remesh_every;
        pt.settings.k0 = self.dt;
        pt.settings.k_max = self.dt_max;
        pt.settings.k_min = self.dt_min;
        pt.settings.t_end = self.t_end;
        pt.settings.max_steps = self.max_steps;
        pt.settings.stationary_tol = self.stationary_tol;
        p.lagged_lu = self.lagged_lu.then(Default::default);
        p
    }

    /// Rough number of unknowns of the interface-adapted mesh (five fields): the uniform
    /// part, `5 · 135 · 4^refinements`, plus the cells in and around the bar, about
    /// `500 · 2^level · (band + 1) / 3` (measured 6270 and 10,750 for levels 3 and 4, band 2).
    /// Call after the levels are validated.
    pub fn estimated_dofs(&self) -> f64 {
        let base = 5.0 * 135.0 * 4f64.powi(i32::from(self.refinements));
        let bar = 500.0 * 2f64.powi(i32::from(self.level)) * (self.band + 1.0) / 3.0;
        base + bar
    }

    fn is_benchmark_setting(&self) -> bool {
        let d = defaults();
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        same(self.rho_s, d.fsi.rho_s)
            && same(self.mu_s, d.fsi.mu_s)
            && same(self.lambda_s, d.fsi.lambda_s)
    }
}

impl BenchmarkCommand for Csm1Args {
    const NAME: &'static str = "csm1";

    fn validate(&self) -> eulerfsi::Result<()> {
        if self.gravity.is_empty() {
            return Err(invalid("gravity", "give at least one value".into()));
        }
        // The flag names first (the library names ν_f `nu-f` and both levels `levels`).
        positive("rho-f", self.rho_f)?;
        positive("viscosity", self.viscosity)?;
        positive("rho-s", self.rho_s)?;
        positive("mu-s", self.mu_s)?;
        if !(self.lambda_s.is_finite() && self.lambda_s > -self.mu_s) {
            return Err(invalid(
                "lambda-s",
                format!(
                    "must be finite and > -mu_s = {}, got {}",
                    num(-self.mu_s),
                    num(self.lambda_s)
                ),
            ));
        }
        if !(1..=12).contains(&self.refinements) {
            return Err(invalid(
                "refinements",
                format!("must be between 1 and 12, got {}", self.refinements),
            ));
        }
        if self.level < self.refinements || self.level > 12 {
            return Err(invalid(
                "level",
                format!(
                    "must be between --refinements {} and 12, got {}",
                    self.refinements, self.level
                ),
            ));
        }
        for &g in &self.gravity {
            non_negative("gravity", g)?;
            self.params(g).validate()?;
        }
        positive("dt", self.dt)?;
        positive("dt-min", self.dt_min)?;
        positive("t-end", self.t_end)?;
        positive("max-move", self.max_move)?;
        positive("stationary-tol", self.stationary_tol)?;
        positive("newton-tol", self.newton_tol)?;
        if !(self.dt_max.is_finite() && self.dt_max >= self.dt) {
            return Err(invalid(
                "dt-max",
                format!("must be >= --dt {}, got {}", num(self.dt), num(self.dt_max)),
            ));
        }
        at_least("dt", self.dt, MIN_DT)?;
        at_least("dt-min", self.dt_min, MIN_DT)?;
        if self.dt_min > self.dt {
            return Err(invalid(
                "dt-min",
                format!("must be <= --dt {}, got {}", num(self.dt), num(self.dt_min)),
            ));
        }
        check_memory(
            "level",
            &format!("the mesh of --level {}", self.level),
            self.estimated_dofs(),
            LU_BYTES_PER_DOF_FSI,
            "lower --level, --refinements or --band",
        )?;
        non_negative("ramp-time", self.ramp_time)?;
        non_negative("newton-rel-tol", self.newton_rel_tol)?;
        if self.max_steps == 0 || self.remesh_every == 0 || self.newton_max_iter == 0 {
            return Err(invalid(
                "max-steps / remesh-every / newton-max-iter",
                "must be at least 1".into(),
            ));
        }
        if self.adaptive == CsmAdaptive::Dwr {
            self.validate_dwr()?;
        }
        Ok(())
    }

    fn run(&self, ctx: &RunContext) -> Result<(), CliError> {
        if self.adaptive == CsmAdaptive::Dwr {
            return self.run_dwr(ctx);
        }
        let started = std::time::Instant::now();
        let mut writer = RecordWriter::create(&ctx.output, Self::NAME, ctx.parameters(self))?;
        let n = self.gravity.len();
        let progress = Progress::counting(ctx.quiet, n, "gravities");
        let mut done: Vec<CsmResult> = Vec::new();
        for (c, &g) in self.gravity.iter().enumerate() {
            progress.working_on(format!("g = {g}: time steps"));
            let log_path = ctx.output.join(format!("csm1_g{g}_steps.jsonl"));
            let mut log = std::fs::File::create(&log_path).map_err(|e| {
                Error::Output(format!("cannot create `{}`: {e}", log_path.display()))
            })?;
            let mut on_step = |s: &eulerfsi::solver::time::StepRecord| {
                if let Ok(line) = serde_json::to_string(s) {
                    let _ = writeln!(log, "{line}");
                }
                if let [ux, uy] = s.monitor[..] {
                    progress.working_on(format!(
                        "g = {g}: step {} t = {:.3} s, u(A) = ({:.3}, {:.3})e-3 m",
                        s.step,
                        s.t,
                        1e3 * ux,
                        1e3 * uy
                    ));
                }
            };
            match csm::solve_pseudo_time(&self.params(g), &mut on_step) {
                Ok((r, sol)) => {
                    let mut rec = CycleRecord {
                        cycle: c,
                        n_dofs: r.n_dofs,
                        n_cells: r.n_cells,
                        h_min: r.h_min,
                        newton_iterations: r.steps.iter().map(|s| s.newton_iterations).sum(),
                        ..Default::default()
                    };
                    rec.values.insert("gravity".into(), g);
                    rec.values.insert(keys::UX_A.into(), r.ux_a);
                    rec.values.insert(keys::UY_A.into(), r.uy_a);
                    rec.values.insert("steps".into(), r.steps.len() as f64);
                    rec.values
                        .insert("stationary".into(), f64::from(u8::from(r.stationary)));
                    rec.values.insert("max_velocity".into(), r.max_velocity);
                    rec.values.insert("lowest_solid_y".into(), r.lowest_solid_y);
                    rec.times.insert("total".into(), r.t_total);
                    writer.push_cycle(rec)?;
                    if !self.no_vtu {
                        csm::write_pictures(&ctx.output, &format!("csm1_g{g}"), &sol)?;
                    }
                    progress.cycle_done(format!(
                        "csm1 [{}/{n}] g = {g}: u(A) = ({:.3}, {:.3})e-3 m, {} steps, {} \
                         unknowns, {}",
                        c + 1,
                        1e3 * r.ux_a,
                        1e3 * r.uy_a,
                        r.steps.len(),
                        r.n_dofs,
                        seconds(r.t_total)
                    ));
                    done.push(r);
                }
                Err(error) => {
                    progress.finish();
                    if !ctx.quiet && !done.is_empty() {
                        print!("{}", self.summary(&done, &ctx.output));
                    }
                    return Err(CliError::Run {
                        error,
                        note: Some(format!(
                            "g = {g} failed; {} holds the runs finished before and {} every \
                             time step of this one",
                            ctx.output.join(RECORD_FILE).display(),
                            log_path.display()
                        )),
                    });
                }
            }
        }
        progress.finish();
        if !ctx.quiet {
            print!("{}", self.summary(&done, &ctx.output));
            println!("total {}", seconds(started.elapsed().as_secs_f64()));
        }
        Ok(())
    }
}

impl Csm1Args {
    fn summary(&self, results: &[CsmResult], dir: &Path) -> String {
        let mut out = format!(
            "\ncsm-1 (Fully Eulerian, {}, level {}), μ_s = {}, λ_s = {}, ρ̂_s = {}\n\n",
            eulerfsi::problems::dfg::element_name(self.element.into()).to_uppercase(),
            self.level,
            self.mu_s,
            self.lambda_s,
            self.rho_s
        );
        let mut table = Table::new(&[
            "g",
            "unknowns",
            "h_min",
            "steps",
            "stationary",
            "u_x(A) [1e-3 m]",
            "u_y(A) [1e-3 m]",
            "time",
        ]);
        for r in results {
            let refs = csm::reference(r.gravity).filter(|_| self.is_benchmark_setting());
            table.row(vec![
                format!("{}", r.gravity),
                r.n_dofs.to_string(),
                format!("{:.5}", r.h_min),
                r.steps.len().to_string(),
                r.stationary.to_string(),
                with_error(1e3 * r.ux_a, refs.map(|x| 1e3 * x.0)),
                with_error(1e3 * r.uy_a, refs.map(|x| 1e3 * x.1)),
                seconds(r.t_total),
            ]);
        }
        out.push_str(&table.render());
        if !self.is_benchmark_setting() {
            out.push_str(
                "(not the benchmark's solid parameters: no comparison with the reference)\n",
            );
        } else if results.iter().any(|r| csm::reference(r.gravity).is_some()) {
            out.push_str("(relative errors against the reference values in parentheses)\n");
        }
        if results.iter().any(|r| !r.stationary) {
            out.push_str(
                "(stationary = false: --max-steps or --t-end was reached before the stationary \
                 test; the values are those of the last step)\n",
            );
        }
        out.push_str(&format!(
            "\nfiles in {}:\n  {RECORD_FILE}  every parameter and every gravity (JSON)\n  \
             csm1_g<G>_steps.jsonl  every time step\n  csm1_g<G>.vtu, csm1_g<G>_bar.png, \
             csm1_g<G>_tip.png  the stationary state\n",
            dir.display()
        ));
        out
    }
}

impl Csm1Args {
    /// The checks of `--adaptive dwr` (after the common ones).
    fn validate_dwr(&self) -> eulerfsi::Result<()> {
        if self.element != Element::Q1 {
            return Err(invalid(
                "adaptive",
                "`dwr` needs `--element q1` (the weights interpolate the Q1 dual into Q2 on \
                 patches)"
                    .into(),
            ));
        }
        if self.gravity.len() != 1 {
            return Err(invalid(
                "gravity",
                format!(
                    "`--adaptive dwr` takes one gravity, got {}",
                    self.gravity.len()
                ),
            ));
        }
        if self.cycles == 0 || self.cycles > MAX_CYCLES {
            return Err(invalid(
                "cycles",
                format!("must be between 1 and {MAX_CYCLES}, got {}", self.cycles),
            ));
        }
        let first = self.estimated_dofs();
        if (self.max_dofs as f64) < first {
            return Err(invalid(
                "max-dofs",
                format!(
                    "the first mesh (--level {}) has about {} unknowns, more than --max-dofs {}",
                    self.level, first as usize, self.max_dofs
                ),
            ));
        }
        check_memory(
            "max-dofs",
            "the largest mesh of the adaptive loop",
            self.max_dofs as f64,
            LU_BYTES_PER_DOF_FSI,
            "lower --max-dofs",
        )
    }

    fn dwr_settings(&self) -> CsmDwrSettings {
        CsmDwrSettings {
            goal: self.goal.into(),
            cycles: self.cycles,
            max_dofs: self.max_dofs,
            ..Default::default()
        }
    }

    /// `--adaptive dwr`: the goal-oriented loop of [`csm_dwr::run`].
    fn run_dwr(&self, ctx: &RunContext) -> Result<(), CliError> {
        let started = std::time::Instant::now();
        let g = self.gravity[0];
        let params = self.params(g);
        let settings = self.dwr_settings();
        let mut writer = RecordWriter::create(&ctx.output, Self::NAME, ctx.parameters(self))?;
        let progress = Progress::new(ctx.quiet, self.cycles);
        progress.working_on(format!("g = {g}, cycle 0: time steps"));
        let log_path = ctx.output.join(format!("csm1_g{g}_dwr_steps.jsonl"));
        let mut log = std::fs::File::create(&log_path)
            .map_err(|e| Error::Output(format!("cannot create `{}`: {e}", log_path.display())))?;
        let mut done: Vec<CsmDwrCycle> = Vec::new();
        let mut write_error: Option<Error> = None;
        let cycles = self.cycles;
        let current = std::cell::Cell::new(0usize);
        let outcome = {
            let mut on_step = |s: &eulerfsi::solver::time::StepRecord| {
                if let Ok(line) = serde_json::to_string(s) {
                    let _ = writeln!(log, "{line}");
                }
                if let [ux, uy] = s.monitor[..] {
                    progress.working_on(format!(
                        "g = {g}, cycle {}: step {} t = {:.3} s, u(A) = ({:.3}, {:.3})e-3 m",
                        current.get(),
                        s.step,
                        s.t,
                        1e3 * ux,
                        1e3 * uy
                    ));
                }
            };
            let mut observer = |c: &CsmDwrCycle| {
                let mut rec = c.record();
                rec.values.insert("gravity".into(), g);
                if let Err(e) = writer.push_cycle(rec) {
                    write_error.get_or_insert(e);
                }
                progress.cycle_done(format!(
                    "csm1 dwr [{}/{cycles}] cycle {}: {} unknowns, u(A) = ({:.3}, {:.3})e-3 m, \
                     estimate {:.3e}, effectivity {}, {}",
                    c.cycle + 1,
                    c.cycle,
                    c.n_dofs,
                    1e3 * c.ux_a,
                    1e3 * c.uy_a,
                    c.estimate,
                    c.effectivity
                        .map_or_else(|| "–".to_string(), |e| format!("{e:.3}")),
                    seconds(c.t_total)
                ));
                done.push(c.clone());
                current.set(c.cycle + 1);
                if c.cycle + 1 < cycles {
                    progress.working_on(format!("cycle {}: solve, dual, estimate", c.cycle + 1));
                }
            };
            csm_dwr::run(&params, &settings, &mut observer, &mut on_step)
        };
        progress.finish();
        if let Some(e) = write_error {
            return Err(e.into());
        }
        match outcome {
            Ok((_, sol)) => {
                if !self.no_vtu {
                    csm::write_pictures(&ctx.output, &format!("csm1_g{g}_dwr_last"), &sol)?;
                }
                if !ctx.quiet {
                    print!("{}", self.dwr_summary(g, &done, &ctx.output));
                    println!("total {}", seconds(started.elapsed().as_secs_f64()));
                }
                Ok(())
            }
            Err(error) => {
                if !ctx.quiet && !done.is_empty() {
                    print!("{}", self.dwr_summary(g, &done, &ctx.output));
                }
                Err(CliError::Run {
                    error,
                    note: Some(format!(
                        "stopped in cycle {}; {} holds the parameters and the cycles finished \
                         before, {} every time step",
                        done.len(),
                        ctx.output.join(RECORD_FILE).display(),
                        log_path.display()
                    )),
                })
            }
        }
    }

    fn dwr_summary(&self, g: f64, cycles: &[CsmDwrCycle], dir: &Path) -> String {
        let goal: TipComponent = self.goal.into();
        let refs = self.is_benchmark_setting();
        let reference = goal.reference(g).filter(|_| refs);
        let mut out = format!(
            "\ncsm-1 DWR (Fully Eulerian, Q1, goal {}), g = {g}, μ_s = {}, λ_s = {}, ρ̂_s = {}\n\n",
            goal.name(),
            self.mu_s,
            self.lambda_s,
            self.rho_s
        );
        let mut table = Table::new(&[
            "cycle",
            "unknowns",
            "h_min",
            "mesh in pseudo-time",
            "Newton",
            "u_x(A) [1e-3 m]",
            "u_y(A) [1e-3 m]",
            "estimate [1e-3 m]",
            "J_ref - J_h [1e-3 m]",
            "effectivity",
            "time",
        ]);
        for c in cycles {
            let err = reference.map(|r| r - c.goal);
            table.row(vec![
                c.cycle.to_string(),
                c.n_dofs.to_string(),
                format!("{:.5}", c.h_min),
                match (c.remeshed, c.first_error.is_some()) {
                    (true, _) => "interface".into(),
                    (false, false) => "fixed".into(),
                    (false, true) => "fixed, retried".into(),
                },
                c.newton_iterations.to_string(),
                format!("{:.3}", 1e3 * c.ux_a),
                format!("{:.3}", 1e3 * c.uy_a),
                format!("{:.3}", 1e3 * c.estimate),
                err.map_or_else(|| "–".into(), |e| format!("{:.3}", 1e3 * e)),
                match (err, refs) {
                    (Some(e), true) => format!("{:.3}", c.estimate / e),
                    _ => "–".into(),
                },
                seconds(c.t_total),
            ]);
        }
        out.push_str(&table.render());
        out.push_str(if reference.is_some() {
            "(estimate η ≈ J - J_h; effectivity η / (J_ref - J_h), J_ref from BENCHMARKS §2.1)\n"
        } else {
            "(no reference for these parameters: no effectivity)\n"
        });
        out.push_str(&format!(
            "\nfiles in {}:\n  {RECORD_FILE}  every parameter and every cycle (JSON)\n  \
             csm1_g{g}_dwr_steps.jsonl  every pseudo-time step\n  csm1_g{g}_dwr_last.vtu, \
             csm1_g{g}_dwr_last_bar.png, csm1_g{g}_dwr_last_tip.png  the last mesh{}\n",
            dir.display(),
            if self.no_vtu { " [off]" } else { "" }
        ));
        out
    }
}
