//! `eulerfsi ball`: the falling elastic ball with contact (seed §6.6.3, BENCHMARKS §3),
//! through [`eulerfsi::problems::ball::run`].
//!
//! Output in the directory of `--output`: `record.json` (every option used; one cycle with the
//! summary at the end), `series.jsonl` (one row of functionals per time step, written as it is
//! computed), `checkpoint.{json,bin}` every `--checkpoint-every` steps (`--resume` continues
//! from there), `ball.pvd` with `ball_NNNNN.vtu` every `--vtu-every` steps, and the PNG time
//! series `falling_ball_*.png`.

use std::collections::BTreeMap;

use clap::ValueEnum;
use serde::{Deserialize, Serialize};

use eulerfsi::error::Error;
use eulerfsi::output::record::{CycleRecord, RecordWriter, RECORD_FILE, SERIES_FILE};
use eulerfsi::output::vtu::write_pvd;
use eulerfsi::problems::ball::{self, BallParams, BallResult, MeshMode, PlotRun, TransferEval};

use super::progress::Progress;
use super::summary::{seconds, Table};
use super::{
    at_least, check_memory, invalid, num, positive, BenchmarkCommand, CliError, RunContext,
    LU_BYTES_PER_DOF_FSI, MIN_DT,
};

/// How the mesh follows the ball.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Adaptive {
    /// Uniform mesh, h = 2^-refinements (the seed's tables).
    Uniform,
    /// Level --refinements in the ball and a band around its interface, level
    /// --base-refinements elsewhere, rebuilt every --remesh-every steps.
    Interface,
}

/// Options of `eulerfsi ball`. The field names are the long flags and the config-file keys.
#[derive(Clone, Debug, PartialEq, clap::Args, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
#[command(
    after_help = "Seed reference (Table 6.4, h = 2^-5, k = 0.01): first contact at \
    t_C ≈ 0.952 with J_v = -0.4977, bounce-off maximum J_v = 0.320 at t_B ≈ 1.105. γ_s is \
    calibrated by the first contact (the ball entering the last cell layer); the largest fall \
    velocity comes earlier here, 0.17 above the wall."
)]
pub struct BallArgs {
    /// Fluid density ρ_f in kg/m³ (finite, > 0).
    #[arg(long, value_name = "KG/M3", default_value_t = BallParams::default().fsi.rho_f, allow_hyphen_values = true)]
    pub rho_f: f64,
    /// Kinematic viscosity ν_f of the fluid in m²/s (finite, > 0).
    #[arg(long, value_name = "M2/S", default_value_t = BallParams::default().fsi.nu_f, allow_hyphen_values = true)]
    pub viscosity: f64,
    /// Reference density ρ̂_s of the ball in kg/m³ (finite, > 0).
    #[arg(long, value_name = "KG/M3", default_value_t = BallParams::default().fsi.rho_s, allow_hyphen_values = true)]
    pub rho_s: f64,
    /// Shear modulus μ_s of the ball in Pa (finite, > 0).
    #[arg(long, value_name = "PA", default_value_t = BallParams::default().fsi.mu_s, allow_hyphen_values = true)]
    pub mu_s: f64,
    /// First Lamé parameter λ_s of the ball in Pa (finite, > -μ_s).
    #[arg(long, value_name = "PA", default_value_t = BallParams::default().fsi.lambda_s, allow_hyphen_values = true)]
    pub lambda_s: f64,
    /// Gravity γ_s acting on the ball only, in m/s² (>= 0); the default is the value
    /// calibrated to the seed's contact time (see docs/results/falling_ball.md).
    #[arg(long, value_name = "M/S2", default_value_t = ball::GAMMA_S, allow_hyphen_values = true)]
    pub gravity: f64,
    /// Time step k in s (at least 1e-9; at most 1e6 steps up to --t-end).
    #[arg(long, value_name = "S", default_value_t = BallParams::default().dt, allow_hyphen_values = true)]
    pub dt: f64,
    /// Final time in s (>= dt).
    #[arg(long, value_name = "S", default_value_t = BallParams::default().t_end, allow_hyphen_values = true)]
    pub t_end: f64,
    /// Level L of the finest cells, h = 2^-L on (-1, 1)² (1 to 9; the mesh must fit in this
    /// machine's memory: 5 (2^(L+1) + 1)² unknowns uniform, at 60 KB each for the direct LU).
    #[arg(long, value_name = "L", default_value_t = BallParams::default().refinements, allow_hyphen_values = true)]
    pub refinements: u8,
    /// Mesh: uniform, or following the interface.
    #[arg(long, value_enum, value_name = "MODE", default_value_t = Adaptive::Uniform)]
    pub adaptive: Adaptive,
    /// Level of the cells away from the ball (--adaptive interface; 1 to --refinements).
    #[arg(long, value_name = "L", default_value_t = BallParams::default().base_refinements, allow_hyphen_values = true)]
    pub base_refinements: u8,
    /// Width of the refined band around the interface in fine-cell diameters (>= 0).
    #[arg(long, value_name = "CELLS", default_value_t = BallParams::default().band, allow_hyphen_values = true)]
    pub band: f64,
    /// Rebuild the mesh every this many steps (--adaptive interface; >= 1).
    #[arg(long, value_name = "N", default_value_t = BallParams::default().remesh_every, allow_hyphen_values = true)]
    pub remesh_every: usize,
    /// Depth of the cut-patch quadrature (each cell split into 2^d × 2^d squares; <= 6).
    #[arg(long, value_name = "D", default_value_t = BallParams::default().fsi.cut_depth, allow_hyphen_values = true)]
    pub cut_depth: u32,
    /// Weight α_u of the harmonic extension of the deformation into the fluid (dimensionless,
    /// > 0).
    #[arg(long, value_name = "A", default_value_t = BallParams::default().fsi.alpha_u, allow_hyphen_values = true)]
    pub alpha_u: f64,
    /// Weight α_p of the pressure extension into the solid (dimensionless, > 0).
    #[arg(long, value_name = "A", default_value_t = BallParams::default().fsi.alpha_p, allow_hyphen_values = true)]
    pub alpha_p: f64,
    /// LPS pressure stabilization constant α_0 of the fluid (dimensionless, >= 0).
    #[arg(long, value_name = "A", default_value_t = BallParams::default().fsi.alpha0, allow_hyphen_values = true)]
    pub alpha0: f64,
    /// Row scale s_d of the deformation equation, in Pa/m² (> 0) [default: μ_s / 0.4²].
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub deformation_scale: Option<f64>,
    /// Newton stops at ‖R‖ <= this times the residual of the resting ball under gravity (> 0).
    #[arg(long, value_name = "TOL", default_value_t = BallParams::default().load_rel_tol, allow_hyphen_values = true)]
    pub newton_tol: f64,
    /// Maximum Newton iterations per geometric iteration (>= 1).
    #[arg(long, value_name = "N", default_value_t = BallParams::default().newton.max_iterations, allow_hyphen_values = true)]
    pub newton_max_iter: usize,
    /// Geometric iterations per step (Newton on the frozen domain, re-frozen; >= 1).
    #[arg(long, value_name = "N", default_value_t = BallParams::default().geometry_iterations, allow_hyphen_values = true)]
    pub geometry_iterations: usize,
    /// The geometric iteration of a step stops when the deformation of the solid's nodes
    /// changes by at most this times the cell size h (dimensionless, > 0).
    #[arg(long, value_name = "TOL", default_value_t = BallParams::default().geometry_tol, allow_hyphen_values = true)]
    pub geometry_tol: f64,
    /// Relaxation ω of the geometric iteration, in (0, 1]: the next domain is frozen at
    /// `x_f + ω (x − x_f)` (1: at the last solution).
    #[arg(long, value_name = "OMEGA", default_value_t = BallParams::default().geometry_relaxation, allow_hyphen_values = true)]
    pub geometry_relaxation: f64,
    /// A failed step is repeated as two half steps, at most this many times nested (<= 10).
    #[arg(long, value_name = "N", default_value_t = BallParams::default().max_halvings, allow_hyphen_values = true)]
    pub max_halvings: u32,
    /// Keep the factorized Jacobian while a Newton step reduces the residual at least by this
    /// factor, in (0, 1] (smaller: more factorizations, fewer iterations).
    #[arg(long, value_name = "RATE", default_value_t = BallParams::default().refactor_rate, allow_hyphen_values = true)]
    pub refactor_rate: f64,
    /// On re-freezing the domain, re-interpolate the iterate at the nodes whose position
    /// changes (`BallParams::refreeze_transfer`).
    #[arg(long)]
    pub refreeze_transfer: bool,
    /// Write a checkpoint every this many steps (0: never).
    #[arg(long, value_name = "N", default_value_t = BallParams::default().checkpoint_every, allow_hyphen_values = true)]
    pub checkpoint_every: usize,
    /// Impose u = 0 on the bottom (default: natural data for the extension everywhere; see
    /// `problems::ball` for why).
    #[arg(long)]
    pub fix_u_bottom: bool,
    /// Factorize with faer's LU (COLAMD) of the equilibrated matrix instead of the multifrontal
    /// LU under nested dissection (the default; same solutions, faster, less memory).
    #[arg(long)]
    pub colamd_lu: bool,
    /// Locally modified finite elements on the interface patches (`ips::modified`: the nodes
    /// slide onto the interface, P1 on eight triangles) in the frozen-domain Newton problems:
    /// the default (the calibration of γ_s uses them); the flag is accepted for old command lines.
    #[arg(long, conflicts_with = "cut_rule")]
    pub locally_modified: bool,
    /// The cut-cell quadrature on interface patches instead of the locally modified patches
    /// (γ_s is not calibrated for it: the ball reaches the last cell layer about 0.1 s earlier).
    #[arg(long)]
    pub cut_rule: bool,
    /// Where the locally modified patches put their moved nodes: `node-value` (where the
    /// node's own value puts its initial point on `∂Ŝ`, the default) or `interpolated` (where
    /// the Q1 interpolant of `u` changes phase).
    #[arg(long, value_name = "RULE", default_value_t = BallParams::default().fsi.crossing_rule)]
    pub crossing_rule: eulerfsi::ips::modified::CrossingRule,
    /// Fail a step whose re-frozen Newton solve fails instead of keeping the previous
    /// geometric iterate's converged solution (`BallParams::geometry_fallback`).
    #[arg(long)]
    pub no_geometry_fallback: bool,
    /// Keep the bottom nodes fluid at this many h outside the reference ball: their u is
    /// constrained where the ball is in the last cell layer (`BallParams::wall_film`; 0: off).
    #[arg(long, value_name = "DELTA", default_value_t = BallParams::default().wall_film)]
    pub wall_film: f64,
    /// Refine the strip y < -1 + --wall-band this many levels more than the ball's h (uniform
    /// mesh only; the wall film then counts in the strip's cells: `BallParams::wall_refinements`).
    #[arg(long, value_name = "N", default_value_t = BallParams::default().wall_refinements)]
    pub wall_refinements: u8,
    /// Height of the refined strip along the bottom (`BallParams::wall_band`).
    #[arg(long, value_name = "H", default_value_t = BallParams::default().wall_band)]
    pub wall_band: f64,
    /// Subdivision depth d of the quadrature of the solid functionals (mass, volume, J_v, solid
    /// stress): cut patches on h/2^d sub-squares (0 to 6). Only the evaluation, not the
    /// equations; the mass error at t = 0 is this rule's area error of the disk.
    #[arg(long, value_name = "D", default_value_t = BallParams::default().functional_depth, allow_hyphen_values = true)]
    pub functional_depth: u32,
    /// Evaluate the solid functionals on the discretization's own solid: the solid P1 triangles
    /// of the resolved locally modified patches (their mass error is the chords' O(h²), one
    /// sign), the point test with --functional-depth elsewhere.
    #[arg(long)]
    pub functionals_on_modified: bool,
    /// Transfer the old solution at the locally modified patches' own (moved) nodes, the old
    /// state evaluated by its own P1/Q1 functions (`BallParams::moved_node_transfer`).
    #[arg(long)]
    pub moved_node_transfer: bool,
    /// How the transfer evaluates the old solution at the transferred points
    /// (`BallParams::transfer_eval`): q1, q2-velocity (the patch's biquadratic interpolant for
    /// the velocity), q2 (for every field) or q2-off-interface (every field, Q1 on the patches
    /// the old interface cuts).
    #[arg(long, value_name = "EVAL", default_value = "q1")]
    pub transfer_eval: TransferEval,
    /// Recompute the old solution's transfer at every Newton iterate, with its derivative in
    /// the Jacobian (`BallParams::newton_transfer`).
    #[arg(long)]
    pub newton_transfer: bool,
    /// Re-freeze the domain at every Newton iterate, with the shape derivative of the moved
    /// nodes in the Jacobian (`BallParams::newton_geometry`).
    #[arg(long)]
    pub newton_geometry: bool,
    /// The transfer linearized at each geometric iterate, its derivative in the Jacobian
    /// (`BallParams::linearized_transfer`).
    #[arg(long)]
    pub linearized_transfer: bool,
    /// Start each step's Newton solve from the linear extrapolation `2 Uⁿ⁻¹ − Uⁿ⁻²`
    /// (`BallParams::linear_predictor`).
    #[arg(long)]
    pub linear_predictor: bool,
    /// Keep points of the IPS solid beyond the `J` guard solid, every solid point's stress
    /// evaluated with its principal stretches saturated smoothly inside the guard's square roots
    /// (`FsiParams::fold_clamp`), instead of switching such points to fluid.
    #[arg(long)]
    pub fold_clamp: bool,
    /// The `J` guard `d` (`FsiParams::solid_det_min`): points of the IPS solid with
    /// `J = det(I − ∇u)` outside `[d, 1/d]` are fluid, or with `--fold-clamp` the bound of the
    /// saturated principal stretches (`√d … 1/√d`). Must lie in (0, 1).
    #[arg(long, value_name = "D", default_value_t = eulerfsi::physics::fully_eulerian::default_solid_det_min())]
    pub solid_det_min: f64,
    /// Continue from the checkpoint in the output directory (same options required).
    #[arg(long)]
    pub resume: bool,
    /// Write a VTU file every this many steps (0: none).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 10,
        allow_hyphen_values = true
    )]
    pub vtu_every: usize,
}

/// Largest number of time steps `--t-end / --dt` accepted.
pub const MAX_STEPS: f64 = 1e6;

impl BallArgs {
    /// Rough number of unknowns (five fields on the nodes): `5 (2^(L+1) + 1)²` on the uniform
    /// mesh of level L over (-1, 1)² (1445 for L = 3); with `--adaptive interface` the
    /// base mesh plus the ball (area π r²) and the band around its perimeter at level L.
    pub fn estimated_dofs(&self) -> f64 {
        let nodes = |l: u8| (2f64.powi(i32::from(l) + 1) + 1.0).powi(2);
        let uniform = 5.0 * nodes(self.refinements);
        match self.adaptive {
            Adaptive::Uniform => uniform,
            Adaptive::Interface => {
                let h = 0.5f64.powi(i32::from(self.refinements));
                let r = ball::RADIUS;
                let fine = std::f64::consts::PI * r * r / (h * h)
                    + 2.0 * std::f64::consts::PI * r / h * (2.0 * self.band + 2.0);
                (5.0 * (nodes(self.base_refinements) + fine)).min(uniform)
            }
        }
    }

    /// The library's parameters for these options.
    pub fn params(&self) -> BallParams {
        let mut p = BallParams::default();
        let f = &mut p.fsi;
        f.rho_f = self.rho_f;
        f.nu_f = self.viscosity;
        f.rho_s = self.rho_s;
        f.mu_s = self.mu_s;
        f.lambda_s = self.lambda_s;
        f.gravity = self.gravity;
        f.cut_depth = self.cut_depth;
        f.alpha_u = self.alpha_u;
        f.alpha_p = self.alpha_p;
        f.alpha0 = self.alpha0;
        f.deformation_scale = self
            .deformation_scale
            .unwrap_or(self.mu_s / (ball::RADIUS * ball::RADIUS));
        p.dt = self.dt;
        p.t_end = self.t_end;
        p.refinements = self.refinements;
        p.mesh = match self.adaptive {
            Adaptive::Uniform => MeshMode::Uniform,
            Adaptive::Interface => MeshMode::Interface,
        };
        p.base_refinements = self.base_refinements;
        p.band = self.band;
        p.remesh_every = self.remesh_every;
        p.load_rel_tol = self.newton_tol;
        p.newton.max_iterations = self.newton_max_iter;
        p.geometry_iterations = self.geometry_iterations;
        p.geometry_tol = self.geometry_tol;
        p.geometry_relaxation = self.geometry_relaxation;
        p.max_halvings = self.max_halvings;
        p.refactor_rate = self.refactor_rate;
        p.refreeze_transfer = self.refreeze_transfer;
        p.checkpoint_every = self.checkpoint_every;
        p.fix_u_bottom = self.fix_u_bottom;
        p.multifrontal = !self.colamd_lu;
        p.fsi.locally_modified = self.locally_modified || !self.cut_rule;
        p.fsi.crossing_rule = self.crossing_rule;
        p.geometry_fallback = !self.no_geometry_fallback;
        p.wall_film = self.wall_film;
        p.wall_refinements = self.wall_refinements;
        p.wall_band = self.wall_band;
        p.functional_depth = self.functional_depth;
        p.functionals_on_modified = self.functionals_on_modified;
        p.moved_node_transfer = self.moved_node_transfer;
        p.transfer_eval = self.transfer_eval;
        p.newton_transfer = self.newton_transfer;
        p.newton_geometry = self.newton_geometry;
        p.linearized_transfer = self.linearized_transfer;
        p.linear_predictor = self.linear_predictor;
        p.fsi.fold_clamp = self.fold_clamp;
        p.fsi.solid_det_min = self.solid_det_min;
        p
    }
}

impl BenchmarkCommand for BallArgs {
    const NAME: &'static str = "ball";

    fn validate(&self) -> eulerfsi::Result<()> {
        // The flag names first (the library calls them load-rel-tol, newton-max-iterations).
        positive("newton-tol", self.newton_tol)?;
        if self.newton_max_iter == 0 {
            return Err(invalid(
                "newton-max-iter",
                "must be at least 1, got 0".into(),
            ));
        }
        if let Some(s) = self.deformation_scale {
            positive("deformation-scale", s)?;
        }
        let p = self.params();
        p.validate()?;
        let steps = p.t_end / p.dt;
        if steps > MAX_STEPS {
            return Err(invalid(
                "dt",
                format!(
                    "--t-end {} / --dt {} is {steps:.3e} time steps, more than {MAX_STEPS:e}; \
                     raise --dt or lower --t-end",
                    num(p.t_end),
                    num(p.dt)
                ),
            ));
        }
        at_least("dt", p.dt, MIN_DT)?;
        check_memory(
            "refinements",
            &format!("the mesh of --refinements {}", self.refinements),
            self.estimated_dofs(),
            LU_BYTES_PER_DOF_FSI,
            "lower --refinements or use --adaptive interface",
        )
    }

    fn run(&self, ctx: &RunContext) -> Result<(), CliError> {
        let started = std::time::Instant::now();
        let params = self.params();
        // Fails before any computation if the directory cannot be created or written.
        // The record holds the deformation scale actually used.
        let mut used = self.clone();
        used.deformation_scale = Some(params.fsi.deformation_scale);
        let mut writer = RecordWriter::create(&ctx.output, Self::NAME, ctx.parameters(&used))?;
        let n_steps = (params.t_end / params.dt).round() as usize;
        let progress = Progress::counting(ctx.quiet, n_steps, "steps");
        let dir = ctx.output.clone();
        let mut pvd: Vec<(f64, String)> = Vec::new();
        let vtu_every = self.vtu_every;
        let mut observe = |v: &ball::StepView| -> eulerfsi::Result<bool> {
            let row = v.row;
            if vtu_every > 0 && row.step.is_multiple_of(vtu_every) {
                let name = format!("ball_{:05}.vtu", row.step);
                ball::write_state_vtu(&dir.join(&name), v.state)?;
                pvd.retain(|(t, _)| *t < row.t - 1e-12);
                pvd.push((row.t, name));
                write_pvd(&dir.join("ball.pvd"), &pvd)?;
            }
            // The step number, not a count of calls: a resumed run continues the bar.
            progress.set_position(row.step);
            if row.step > 0 && row.step.is_multiple_of(10) {
                progress.note(format!(
                    "ball step {:5}/{n_steps}: t = {:.3}, J_v = {:+.4}, gap = {:.4}, volume = {:.5}, \
                     mass error {:+.2e}, {} Newton, {}",
                    row.step,
                    row.t,
                    row.jv,
                    row.gap,
                    row.volume,
                    row.mass_error / ball::exact_mass(&params),
                    row.newton_iterations,
                    seconds(row.seconds)
                ));
            }
            progress.working_on(format!(
                "t = {:.3}, J_v = {:+.4}, gap = {:.4}, {} Newton",
                row.t, row.jv, row.gap, row.newton_iterations
            ));
            Ok(true)
        };
        let outcome = ball::run(&params, Some(&ctx.output), self.resume, &mut observe);
        progress.finish();
        let (result, rows) = outcome?;
        if rows.len() >= 2 {
            ball::write_plots(
                &ctx.output,
                &[PlotRun {
                    label: format!("h = 2^-{}, k = {}", params.refinements, params.dt),
                    rows: &rows,
                    result: &result,
                }],
            )?;
        }
        let mut record = cycle_record(&result);
        if let Some(last) = rows.last() {
            record.n_cells = last.n_cells;
        }
        // The finest cells are squares of side 2^-L.
        record.h_min = std::f64::consts::SQRT_2 * 0.5f64.powi(i32::from(params.refinements));
        writer.push_cycle(record)?;
        if !ctx.quiet {
            print!("{}", summary(&result, ctx, self.vtu_every > 0));
            println!("total {}", seconds(started.elapsed().as_secs_f64()));
        }
        match &result.error {
            None => Ok(()),
            Some(e) => Err(CliError::Run {
                error: Error::NewtonFailed {
                    iterations: 0,
                    reason: e.clone(),
                    history: Vec::new(),
                },
                note: Some(format!(
                    "{} holds the {} steps computed before; rerun with --resume to continue from \
                     the last checkpoint",
                    ctx.output.join(SERIES_FILE).display(),
                    rows.len().saturating_sub(1)
                )),
            }),
        }
    }
}

/// The summary as the record's one cycle.
fn cycle_record(r: &BallResult) -> CycleRecord {
    let mut values = BTreeMap::new();
    values.insert("t".into(), r.t);
    values.insert("mass_error_l2".into(), r.mass_error_l2);
    values.insert("mass_error_l2_rel".into(), r.mass_error_l2_rel);
    values.insert("min_gap".into(), r.min_gap.0);
    values.insert("min_volume_rel".into(), r.min_volume_rel.0);
    if let Some(t) = r.first_contact {
        values.insert("t_first_contact".into(), t);
    }
    if let Some(c) = r.contact {
        values.insert("t_contact".into(), c.t);
        values.insert("jv_contact".into(), c.jv);
    }
    if let Some(b) = r.bounce {
        values.insert("t_bounce".into(), b.t);
        values.insert("jv_bounce".into(), b.jv);
    }
    let mut times = BTreeMap::new();
    times.insert("total".into(), r.seconds);
    times.insert("per_step".into(), r.seconds_per_step);
    CycleRecord {
        cycle: 0,
        n_dofs: r.n_dofs,
        newton_iterations: (r.mean_newton * (r.t / r.dt.max(1e-300))).round() as usize,
        times,
        values,
        ..Default::default()
    }
}

/// The closing summary.
fn summary(r: &BallResult, ctx: &RunContext, vtu: bool) -> String {
    let mut out = format!(
        "\nfalling ball, h = 2^-{}, k = {}, γ_s = {}: t = {:.3} reached, {} unknowns\n\n",
        r.refinements, r.dt, r.gravity, r.t, r.n_dofs
    );
    let mut t = Table::new(&[
        "quantity",
        "value",
        "seed (h = 2^-5, k = 0.01)",
        "deviation",
    ]);
    let dev = |v: Option<f64>, seed: f64| {
        v.map(|v| format!("{:+.1} %", 100.0 * (v - seed) / seed.abs()))
            .unwrap_or_default()
    };
    let shown = |v: Option<f64>| {
        v.map(|v| format!("{v:.4}"))
            .unwrap_or_else(|| "not reached".into())
    };
    let rows: [(&str, Option<f64>, f64); 5] = [
        (
            "first contact t_C (gap < h)",
            r.first_contact,
            ball::T_CONTACT_SEED,
        ),
        (
            "t of largest fall velocity",
            r.contact.map(|e| e.t),
            ball::T_CONTACT_SEED,
        ),
        (
            "J_v largest fall velocity",
            r.contact.map(|e| e.jv),
            ball::SEED_FALL_VELOCITY[0][0],
        ),
        ("t_B", r.bounce.map(|e| e.t), ball::T_BOUNCE_SEED),
        (
            "J_v after bounce",
            r.bounce.map(|e| e.jv),
            ball::SEED_BOUNCE_VELOCITY[0][0],
        ),
    ];
    for (name, v, seed) in rows {
        t.row(vec![name.into(), shown(v), format!("{seed}"), dev(v, seed)]);
    }
    t.row(vec![
        "mass error L2 (rel.)".into(),
        format!("{:.3e}", r.mass_error_l2_rel),
        format!("{:.2e}", ball::SEED_MASS_ERROR[0][0]),
        format!("(over [0, {:.2}])", r.t),
    ]);
    t.row(vec![
        "smallest gap".into(),
        format!("{:.4} (t = {:.3})", r.min_gap.0, r.min_gap.1),
        String::new(),
    ]);
    t.row(vec![
        "Newton per step (max)".into(),
        format!("{:.1} ({})", r.mean_newton, r.max_newton),
        String::new(),
    ]);
    out.push_str(&t.render());
    out.push_str(&format!(
        "\nfiles in {}:\n  {RECORD_FILE}  options and summary\n  {SERIES_FILE}  functionals per step \
         (t, mass, volume, vy_integral, vy_mean, wall_stress, solid_stress, gap)\n{}  \
         falling_ball_*.png  time series plots\n",
        ctx.output.display(),
        if vtu {
            "  ball.pvd + ball_NNNNN.vtu  ParaView time series\n"
        } else {
            ""
        }
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_library_defaults() {
        let a = BallArgs {
            rho_f: 1e3,
            viscosity: 1e-2,
            rho_s: 1e3,
            mu_s: 1e4,
            lambda_s: 4e4,
            gravity: ball::GAMMA_S,
            dt: 0.01,
            t_end: 2.0,
            refinements: 5,
            adaptive: Adaptive::Uniform,
            base_refinements: 3,
            band: 3.0,
            remesh_every: 1,
            cut_depth: 3,
            alpha_u: 1.0,
            alpha_p: 1e-4,
            alpha0: BallParams::default().fsi.alpha0,
            deformation_scale: None,
            newton_tol: BallParams::default().load_rel_tol,
            newton_max_iter: BallParams::default().newton.max_iterations,
            geometry_iterations: BallParams::default().geometry_iterations,
            geometry_tol: BallParams::default().geometry_tol,
            geometry_relaxation: BallParams::default().geometry_relaxation,
            max_halvings: BallParams::default().max_halvings,
            refactor_rate: BallParams::default().refactor_rate,
            refreeze_transfer: false,
            checkpoint_every: BallParams::default().checkpoint_every,
            fix_u_bottom: false,
            colamd_lu: false,
            locally_modified: false,
            cut_rule: false,
            crossing_rule: BallParams::default().fsi.crossing_rule,
            no_geometry_fallback: false,
            wall_film: BallParams::default().wall_film,
            wall_refinements: BallParams::default().wall_refinements,
            wall_band: BallParams::default().wall_band,
            functional_depth: BallParams::default().functional_depth,
            functionals_on_modified: false,
            moved_node_transfer: false,
            transfer_eval: TransferEval::Q1,
            newton_transfer: false,
            newton_geometry: false,
            linearized_transfer: false,
            linear_predictor: false,
            fold_clamp: false,
            solid_det_min: eulerfsi::physics::fully_eulerian::default_solid_det_min(),
            resume: false,
            vtu_every: 10,
        };
        assert_eq!(a.params(), BallParams::default());
        a.validate().unwrap();
        let mut b = a.clone();
        b.dt = 0.0;
        assert!(b.validate().unwrap_err().to_string().contains("dt"));
    }
}
