//! Progress of long jobs: a bar on a terminal, plain lines when stderr is a file or a pipe
//! (batch logs of Slurm and Kubernetes jobs, where a bar would be invisible or garbage).

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use miette::{IntoDiagnostic, Result};

use super::output::errln;

/// Shortest interval between two plain progress lines.
const LINE_INTERVAL: Duration = Duration::from_secs(10);

/// Progress over `total` units of `what` ("cases", "failures").
pub struct Progress {
    bar: Option<ProgressBar>,
    what: &'static str,
    total: u64,
    done: u64,
    start: Instant,
    last_line: Option<Instant>,
}

impl Progress {
    /// Start showing progress.
    pub fn new(total: u64, what: &'static str) -> Result<Progress> {
        let bar = if std::io::stderr().is_terminal() {
            let bar = ProgressBar::new(total);
            bar.set_style(
                ProgressStyle::with_template(&format!(
                    "{{bar:40}} {{pos}}/{{len}} {what}, {{elapsed}} (eta {{eta}}) {{msg}}"
                ))
                .into_diagnostic()?,
            );
            Some(bar)
        } else {
            None
        };
        Ok(Progress {
            bar,
            what,
            total,
            done: 0,
            start: Instant::now(),
            last_line: None,
        })
    }

    /// One more unit done, described by `message`; `notable` ones (errors) always get a
    /// line in batch logs, the others at most one every ten seconds.
    pub fn step(&mut self, message: &str, notable: bool) {
        self.done += 1;
        match &self.bar {
            Some(bar) => {
                bar.set_message(message.to_string());
                bar.inc(1);
            }
            None => {
                let due = self.last_line.is_none_or(|t| t.elapsed() >= LINE_INTERVAL);
                if notable || due || self.done == self.total {
                    errln!(
                        "[{}/{} {}, {:.0} s] {message}",
                        self.done,
                        self.total,
                        self.what,
                        self.start.elapsed().as_secs_f64()
                    );
                    self.last_line = Some(Instant::now());
                }
            }
        }
    }

    /// Stop showing progress.
    pub fn finish(self) {
        if let Some(bar) = self.bar {
            bar.finish_and_clear();
        }
    }
}
