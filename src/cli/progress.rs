//! Progress of a run over refinement cycles, on stderr.
//!
//! * On a terminal: an [`indicatif`] bar over the cycles with a spinner and a message naming
//!   the mesh being solved; each finished cycle is also printed as a line above the bar.
//! * Not a terminal (a pipe, a log file, CI): one plain line per finished cycle.
//! * `--quiet`: nothing.

use std::io::IsTerminal;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressStyle};

/// Where progress goes.
pub enum Progress {
    /// An animated bar on a terminal.
    Bar(ProgressBar),
    /// One line per finished cycle.
    Plain,
    /// Nothing.
    Quiet,
}

impl Progress {
    /// A reporter for `n_cycles` cycles: a bar if stderr is a terminal, plain lines otherwise,
    /// nothing if `quiet`.
    pub fn new(quiet: bool, n_cycles: usize) -> Self {
        if quiet {
            return Progress::Quiet;
        }
        if !std::io::stderr().is_terminal() {
            return Progress::Plain;
        }
        let bar = ProgressBar::new(n_cycles as u64);
        let style = ProgressStyle::with_template(
            "{spinner:.green} [{elapsed_precise}] {bar:30.cyan/blue} {pos}/{len} cycles  {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
        bar.set_style(style);
        bar.enable_steady_tick(Duration::from_millis(120));
        Progress::Bar(bar)
    }

    /// Says what is being computed now (shown next to the bar only).
    pub fn working_on(&self, message: String) {
        if let Progress::Bar(bar) = self {
            bar.set_message(message);
        }
    }

    /// Reports a finished cycle.
    pub fn cycle_done(&self, line: String) {
        match self {
            Progress::Bar(bar) => {
                bar.println(line);
                bar.inc(1);
            }
            Progress::Plain => eprintln!("{line}"),
            Progress::Quiet => {}
        }
    }

    /// Removes the bar (before the summary or an error is printed).
    pub fn finish(&self) {
        if let Progress::Bar(bar) = self {
            bar.finish_and_clear();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish();
    }
}
