//! Terminal concerns shared by every command: colour, exit codes, JSON printing.

use std::process::ExitCode;

use miette::{IntoDiagnostic, Result};

/// What a command reports back to `main`: whether it found problems.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Everything is fine (exit 0).
    Ok,
    /// The command ran and found problems: diagnostics with errors, a failed run (exit 1).
    Findings,
}

impl Outcome {
    /// The process exit code for this outcome.
    pub fn exit_code(self) -> ExitCode {
        match self {
            Outcome::Ok => ExitCode::SUCCESS,
            Outcome::Findings => ExitCode::from(1),
        }
    }
}

/// Whether colour may be used on stderr/stdout: `NO_COLOR` set (to anything) turns it off.
pub fn color_enabled() -> bool {
    std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty())
}

/// Configure miette's renderer once, honouring `NO_COLOR`.
pub fn init_color() {
    let color = color_enabled() && std::io::IsTerminal::is_terminal(&std::io::stderr());
    // A second call fails harmlessly; keep the first configuration.
    let _ = miette::set_hook(Box::new(move |_| {
        Box::new(
            miette::MietteHandlerOpts::new()
                .color(color)
                .unicode(color)
                .build(),
        )
    }));
}

/// Set once an output file goes to standard output (`-o -`): what the command prints
/// (its report, its JSON summary) goes to stderr then, so stdout carries the file alone.
static STDOUT_IS_DATA: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Give standard output to an output file: [`outln`] and [`out`] write to stderr from now on.
pub fn give_stdout_to_data() {
    STDOUT_IS_DATA.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// Whether an output file has standard output ([`give_stdout_to_data`]).
pub fn stdout_is_data() -> bool {
    STDOUT_IS_DATA.load(std::sync::atomic::Ordering::Relaxed)
}

/// `println!` for data on stdout that ignores a closed pipe (`vlamotor ... | head`):
/// the reader leaving early is not an error, and must not be a panic. Once an output file
/// has stdout ([`give_stdout_to_data`]) it prints to stderr.
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if $crate::cli::output::stdout_is_data() {
            let _ = writeln!(std::io::stderr(), $($t)*);
        } else {
            let _ = writeln!(std::io::stdout(), $($t)*);
        }
    }};
}

/// `print!` counterpart of [`outln`].
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if $crate::cli::output::stdout_is_data() {
            let _ = write!(std::io::stderr(), $($t)*);
        } else {
            let _ = write!(std::io::stdout(), $($t)*);
        }
    }};
}

/// `eprintln!` for messages on stderr that ignores a closed pipe: `eprintln!` panics
/// (exit 101) when the reader of stderr has gone, and a message nobody can read is no
/// reason to crash or to change the exit code.
macro_rules! errln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

/// `eprint!` counterpart of [`errln`].
macro_rules! err {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stderr(), $($t)*);
    }};
}

pub(crate) use {err, errln, out, outln};

/// Print a serialisable value as pretty JSON on stdout.
pub fn print_json<T: serde::Serialize + ?Sized>(value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).into_diagnostic()?;
    outln!("{text}");
    Ok(())
}

/// A warning when records of more than one vlamotor build lie in one folder (`builds`:
/// build → records), `None` when they are of one.
pub fn mixed_builds(builds: &std::collections::BTreeMap<String, usize>) -> Option<String> {
    (builds.len() > 1).then(|| {
        let list: Vec<String> = builds.iter().map(|(b, n)| format!("{b} × {n}")).collect();
        format!(
            "records of {} builds of vlamotor: {}",
            builds.len(),
            list.join(", ")
        )
    })
}
