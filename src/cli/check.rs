//! `vlamotor check`: check programs written by hand.

use std::path::PathBuf;

use clap::Args;
use miette::Result;

use vlamotor::check::input::{MAX_PROGRAM_BYTES, detect_form};
use vlamotor::check::{CheckReport, check_text};
use vlamotor::diag::render::{Source, counts, render_human};
use vlamotor::fsio::read_text;

use super::Format;
use super::common::{ContextArgs, SkillsArgs, human_options};
use super::output::{Outcome, err, outln, print_json};
use super::paths::Paths;

/// Arguments of `vlamotor check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Programs to check (`.repair` or `.json`; `-` reads standard input).
    #[arg(required = true, value_name = "FILE")]
    pub files: Vec<PathBuf>,
    #[command(flatten)]
    pub context: ContextArgs,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
    #[command(flatten)]
    pub skills: SkillsArgs,
}

/// Run `vlamotor check`.
pub fn run(args: CheckArgs) -> Result<Outcome> {
    Paths::new()
        .read_all("FILE", &args.files)
        .read("--scene", args.context.scene.as_deref())
        .read_dirs("--skills", &args.skills.dirs)
        .check()?;
    let (registry, declaration_errors) = args.skills.load()?;
    let scene = args.context.load_scene()?;
    let options = args.context.options(scene.as_ref());
    let origin = args
        .context
        .scene
        .as_ref()
        .map_or_else(String::new, |p| p.display().to_string());
    let found = scene
        .as_ref()
        .map(|s| super::scene_checks::findings(s, &origin, args.format));
    // A scene no run can mean anything from fails the check, whatever the program.
    let mut all_ok = !declaration_errors && found.iter().flatten().all(|w| !w.is_error());
    let mut verdicts = Vec::new();
    for path in &args.files {
        let text = read_text(path, MAX_PROGRAM_BYTES)?;
        let name = path.display().to_string();
        let report = check_text(&text, detect_form(&name, &text), &registry, &options);
        all_ok &= report.ok();
        let source = Source {
            name: &name,
            text: &text,
        };
        match args.format {
            Format::Json => {
                let mut v = report.to_json(Some(source));
                if let Some(found) = &found {
                    v["scene_warnings"] = super::scene_checks::to_json(found);
                    if found.iter().any(|w| w.is_error()) {
                        v["ok"] = serde_json::json!(false);
                    }
                }
                if args.files.len() > 1 {
                    v["file"] = serde_json::json!(name);
                }
                verdicts.push(v);
            }
            Format::Human => {
                err!(
                    "{}",
                    render_human(&report.diagnostics, Some(source), human_options())
                );
                let (errors, warnings) = counts(&report.diagnostics);
                if report.ok() {
                    outln!(
                        "{name}: ok ({} step{}, {warnings} warning{})",
                        step_count(&report),
                        plural(step_count(&report)),
                        plural(warnings)
                    );
                } else {
                    outln!(
                        "{name}: {errors} error{}, {warnings} warning{}",
                        plural(errors),
                        plural(warnings)
                    );
                }
            }
        }
    }
    if let (Some(found), Format::Human) = (&found, args.format)
        && !found.is_empty()
    {
        let errors = found.iter().filter(|w| w.is_error()).count();
        let warnings = found.len() - errors;
        outln!(
            "{origin}: {errors} error{}, {warnings} warning{} in the scene",
            plural(errors),
            plural(warnings)
        );
    }
    if args.format == Format::Json {
        match verdicts.as_slice() {
            [one] => print_json(one)?,
            many => print_json(many)?,
        }
    }
    Ok(if all_ok {
        Outcome::Ok
    } else {
        Outcome::Findings
    })
}

fn step_count(report: &CheckReport) -> usize {
    report.program.as_ref().map_or(0, |p| p.steps.len())
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}
