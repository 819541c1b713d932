//! `vlamotor vlm-check`: validate a model's raw answer.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use miette::Result;

use vlamotor::check::input::MAX_PROGRAM_BYTES;
use vlamotor::check::vlm::{VlmOptions, vlm_check};
use vlamotor::diag::render::{Source, counts, render_human, render_prompt};
use vlamotor::fsio::read_text;

use super::common::{ContextArgs, SkillsArgs, human_options};
use super::output::{Outcome, err, out, outln, print_json};
use super::paths::Paths;

/// Output formats of `vlm-check`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Default)]
pub enum VlmFormat {
    /// Diagnostics for people.
    #[default]
    Human,
    /// `{"ok", "program", "diagnostics"}` for tools.
    Json,
    /// The re-prompt text to send back to the model.
    Prompt,
}

/// Arguments of `vlamotor vlm-check`.
#[derive(Debug, Args)]
pub struct VlmCheckArgs {
    /// The model's raw answer; `-` or nothing reads standard input.
    #[arg(value_name = "FILE", default_value = "-")]
    pub file: PathBuf,
    #[command(flatten)]
    pub context: ContextArgs,
    /// Treat lenient repairs (fences, prose, trailing commas…) as errors; repairs that lose
    /// text (a cut-off step, a skill call left out) are errors without it.
    #[arg(long)]
    pub strict: bool,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: VlmFormat,
    #[command(flatten)]
    pub skills: SkillsArgs,
}

/// Run `vlamotor vlm-check`.
pub fn run(args: VlmCheckArgs) -> Result<Outcome> {
    Paths::new()
        .read("FILE", Some(&args.file))
        .read("--scene", args.context.scene.as_deref())
        .read_dirs("--skills", &args.skills.dirs)
        .check()?;
    let (registry, declaration_errors) = args.skills.load()?;
    let scene = args.context.load_scene()?;
    let raw = read_text(&args.file, MAX_PROGRAM_BYTES)?;
    let options = VlmOptions {
        check: args.context.options(scene.as_ref()),
        strict: args.strict,
    };
    let verdict = vlm_check(&raw, &registry, &options);
    let name = if args.file.as_os_str() == "-" {
        "<stdin>".to_string()
    } else {
        args.file.display().to_string()
    };
    let source = Source {
        name: &name,
        text: &verdict.source_text,
    };
    let report = &verdict.report;
    match args.format {
        VlmFormat::Json => print_json(&report.to_json(Some(source)))?,
        VlmFormat::Prompt => out!("{}", render_prompt(&report.diagnostics, Some(source))),
        VlmFormat::Human => {
            err!(
                "{}",
                render_human(&report.diagnostics, Some(source), human_options())
            );
            let (errors, warnings) = counts(&report.diagnostics);
            let form = match verdict.form {
                Some(vlamotor::lang::Form::Json) => "JSON program",
                Some(vlamotor::lang::Form::Dsl) => "DSL program",
                None => "no program",
            };
            if report.ok() {
                outln!(
                    "{name}: ok: {form}, {} steps, {warnings} warning{}",
                    report.program.as_ref().map_or(0, |p| p.steps.len()),
                    if warnings == 1 { "" } else { "s" }
                );
            } else {
                outln!(
                    "{name}: {form}: {errors} error{}, {warnings} warning{}",
                    if errors == 1 { "" } else { "s" },
                    if warnings == 1 { "" } else { "s" }
                );
            }
        }
    }
    Ok(if report.ok() && !declaration_errors {
        Outcome::Ok
    } else {
        Outcome::Findings
    })
}
