//! Progress of a run over refinement cycles (or time steps, or gravities), on stderr.
//!
//! * On a terminal: an [`indicatif`] bar over the cycles with a spinner and a message naming
//!   the mesh being solved (or the time step); each finished cycle is also printed as a line
//!   above the bar.
//! * Not a terminal (a pipe, a log file, CI): one plain line per finished cycle.
//! * `--quiet`: nothing.
//!
//! On a terminal the message next to the bar also shows the current Newton iteration and its
//! residual ([`eulerfsi::solver::newton::set_iteration_observer`]).

use std::io::IsTerminal;
use std::rc::Rc;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressStyle};

/// Where progress goes.
pub enum Progress {
    /// An animated bar on a terminal, and the message of what is being computed (the Newton
    /// observer appends the iteration to it).
    Bar(ProgressBar, Rc<std::cell::RefCell<String>>),
    /// One line per finished cycle.
    Plain,
    /// Nothing.
    Quiet,
}

impl Progress {
    /// A reporter for `n_cycles` cycles: a bar if stderr is a terminal, plain lines otherwise,
    /// nothing if `quiet`.
    pub fn new(quiet: bool, n_cycles: usize) -> Self {
        Self::counting(quiet, n_cycles, "cycles")
    }

    /// A reporter for `n` items named `unit` (`"cycles"`, `"steps"`, `"gravities"`).
    pub fn counting(quiet: bool, n: usize, unit: &str) -> Self {
        let n_cycles = n;
        if quiet {
            return Progress::Quiet;
        }
        if !std::io::stderr().is_terminal() {
            return Progress::Plain;
        }
        let bar = ProgressBar::new(n_cycles as u64);
        let style = ProgressStyle::with_template(
            &format!(
                "{{spinner:.green}} [{{elapsed_precise}}] {{bar:30.cyan/blue}} {{pos}}/{{len}} {unit}  {{msg}}"
            ),
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
        bar.set_style(style);
        bar.enable_steady_tick(Duration::from_millis(120));
        let base: Rc<std::cell::RefCell<String>> = Rc::default();
        let (b, m) = (bar.clone(), base.clone());
        eulerfsi::solver::newton::set_iteration_observer(Some(Box::new(move |it, r| {
            b.set_message(format!("{} · Newton {it}: ‖R‖ = {r:.2e}", m.borrow()));
        })));
        Progress::Bar(bar, base)
    }

    /// Says what is being computed now (shown next to the bar only).
    pub fn working_on(&self, message: String) {
        if let Progress::Bar(bar, base) = self {
            bar.set_message(message.clone());
            *base.borrow_mut() = message;
        }
    }

    /// Reports a finished cycle.
    pub fn cycle_done(&self, line: String) {
        match self {
            Progress::Bar(bar, _) => {
                bar.println(line);
                bar.inc(1);
            }
            Progress::Plain => eprintln!("{line}"),
            Progress::Quiet => {}
        }
    }

    /// Sets the bar to `n` finished items (a resumed run starts where it stopped).
    pub fn set_position(&self, n: usize) {
        if let Progress::Bar(bar, _) = self {
            bar.set_position(n as u64);
        }
    }

    /// Prints a line (above the bar on a terminal) without advancing.
    pub fn note(&self, line: String) {
        match self {
            Progress::Bar(bar, _) => bar.println(line),
            Progress::Plain => eprintln!("{line}"),
            Progress::Quiet => {}
        }
    }

    /// Removes the bar (before the summary or an error is printed).
    pub fn finish(&self) {
        if let Progress::Bar(bar, _) = self {
            bar.finish_and_clear();
            eulerfsi::solver::newton::set_iteration_observer(None);
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish();
    }
}
