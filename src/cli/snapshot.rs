//! `vlamotor snapshot`: snapshot tests of grounding for programs and user skills.

use std::path::PathBuf;

use clap::Args;
use miette::{GraphicalReportHandler, GraphicalTheme, Result};
use serde_json::json;

use vlamotor::diag::render::{Source, render_human, to_json};
use vlamotor::snapshot::{
    Problem, ProgramReport, SnapshotOptions, Status, find_programs, snapshot_program,
};

use super::Format;
use super::common::{SkillsArgs, human_options};
use super::output::{Outcome, color_enabled, err, errln, out, outln, print_json};
use super::paths::Paths;

/// Arguments of `vlamotor snapshot`.
#[derive(Debug, Args)]
pub struct SnapshotArgs {
    /// Folders of programs (`.repair` or `.json`), searched recursively, or program files.
    #[arg(required = true, value_name = "DIR")]
    pub roots: Vec<PathBuf>,
    /// Make new and changed plans the snapshots (instead of writing `NAME.snap.new`).
    #[arg(long)]
    pub accept: bool,
    /// Also run each program in physics and snapshot each step's outcome, the task verdict
    /// and the error signal (`NAME.physics.snap`).
    #[arg(long)]
    pub physics: bool,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
    #[command(flatten)]
    pub skills: SkillsArgs,
}

/// Run `vlamotor snapshot`.
pub fn run(args: SnapshotArgs) -> Result<Outcome> {
    let why = "the snapshots are kept beside the programs";
    args.roots
        .iter()
        .fold(Paths::new(), |paths, root| {
            paths.read_named("DIR", Some(root), why)
        })
        .read_dirs("--skills", &args.skills.dirs)
        .check()?;
    let (registry, declaration_errors) = args.skills.load()?;
    let programs = find_programs(&args.roots)?;
    let options = SnapshotOptions {
        physics: args.physics,
        accept: args.accept,
    };
    let mut reports = Vec::with_capacity(programs.len());
    for program in &programs {
        let report = snapshot_program(program, &registry, options)?;
        if args.format == Format::Human {
            print_human(&report, args.accept);
        }
        reports.push(report);
    }
    let count = |s: Status| reports.iter().filter(|r| r.status == s).count();
    let (ok, new, changed, errors) = (
        count(Status::Ok),
        count(Status::New),
        count(Status::Changed),
        count(Status::Error),
    );
    match args.format {
        Format::Json => print_json(&json!({
            "programs": reports.iter().map(report_json).collect::<Vec<_>>(),
            "summary": {"ok": ok, "new": new, "changed": changed, "error": errors},
        }))?,
        Format::Human => {
            let verb = if args.accept && new + changed > 0 {
                " (accepted)"
            } else {
                ""
            };
            outln!(
                "{} program{}: {ok} ok, {new} new, {changed} changed{verb}, {errors} error{}",
                reports.len(),
                plural(reports.len()),
                plural(errors)
            );
            if !args.accept && new + changed > 0 {
                outln!(
                    "review the .snap.new files; rerun with --accept (or `cargo insta review`) to make them the snapshots"
                );
            }
        }
    }
    // Accepting is the review: what it accepted is no longer a finding.
    let findings = errors > 0 || declaration_errors || (!args.accept && new + changed > 0);
    Ok(if findings {
        Outcome::Findings
    } else {
        Outcome::Ok
    })
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

fn print_human(report: &ProgramReport, accept: bool) {
    let name = report.program.display();
    match &report.problem {
        Some(problem) => {
            outln!("{name}: error");
            print_problem(report, problem);
        }
        None => {
            let written: Vec<String> = report
                .files
                .iter()
                .filter_map(|f| f.written.as_ref())
                .map(|p| p.display().to_string())
                .collect();
            let what = if accept { "accepted" } else { "wrote" };
            if written.is_empty() {
                outln!("{name}: {}", report.status.as_str());
            } else {
                outln!(
                    "{name}: {} ({what} {})",
                    report.status.as_str(),
                    written.join(", ")
                );
            }
            if let Some(diff) = report.diff() {
                print_diff(&diff);
            }
        }
    }
}

fn print_problem(report: &ProgramReport, problem: &Problem) {
    match problem {
        Problem::Check { text, diagnostics } => {
            let name = report.program.display().to_string();
            err!(
                "{}",
                render_human(
                    diagnostics,
                    Some(Source { name: &name, text }),
                    human_options()
                )
            );
            errln!(
                "{name} does not check, so it is not grounded; fix it, or `vlamotor check` it with its scene"
            );
        }
        Problem::Error(e) => {
            let theme = if human_options().color {
                GraphicalTheme::unicode()
            } else {
                GraphicalTheme::none()
            };
            let mut text = String::new();
            match GraphicalReportHandler::new_themed(theme).render_report(&mut text, e) {
                Ok(()) => err!("{text}"),
                Err(_) => errln!("error: {e}"),
            }
        }
    }
}

fn print_diff(diff: &str) {
    let color = color_enabled() && std::io::IsTerminal::is_terminal(&std::io::stdout());
    for line in diff.lines() {
        let paint = match line.as_bytes().first() {
            _ if !color => None,
            Some(b'-') | Some(b'+') if line.starts_with("---") || line.starts_with("+++") => {
                Some("1")
            }
            Some(b'-') => Some("31"),
            Some(b'+') => Some("32"),
            Some(b'@') => Some("36"),
            _ => None,
        };
        match paint {
            Some(code) => out!("\x1b[{code}m{line}\x1b[0m\n"),
            None => out!("{line}\n"),
        }
    }
}

fn report_json(report: &ProgramReport) -> serde_json::Value {
    let name = report.program.display().to_string();
    let (diagnostics, error) = match &report.problem {
        Some(Problem::Check { text, diagnostics }) => (
            diagnostics
                .iter()
                .map(|d| to_json(d, Some(Source { name: &name, text })))
                .collect::<Vec<_>>(),
            Some(format!("{name} does not check")),
        ),
        Some(Problem::Error(e)) => (Vec::new(), Some(e.to_string())),
        None => (Vec::new(), None),
    };
    json!({
        "program": name,
        "scene": report.scene.as_ref().map(|p| p.display().to_string()),
        "status": report.status,
        "diff": report.diff(),
        "snapshots": report.files.iter().map(|f| json!({
            "kind": f.kind,
            "snapshot": f.snapshot.display().to_string(),
            "status": f.status,
            "written": f.written.as_ref().map(|p| p.display().to_string()),
            "accepted": f.accepted,
            "diff": f.diff,
        })).collect::<Vec<_>>(),
        "error": error,
        "diagnostics": diagnostics,
    })
}
