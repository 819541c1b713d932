//! `vlamotor fmt`: canonical formatting and DSL ⇄ JSON conversion.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use miette::{IntoDiagnostic, Result, miette};

use vlamotor::check::input::{MAX_PROGRAM_BYTES, detect_form, read_program};
use vlamotor::diag::has_errors;
use vlamotor::diag::render::{Source, render_human};
use vlamotor::fsio::{read_text, write_atomic};
use vlamotor::lang::Form;
use vlamotor::lang::printer::{to_dsl, to_json};

use super::common::{SkillsArgs, human_options};
use super::output::{Outcome, err, errln, out, outln};
use super::paths::Paths;

/// The form to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Target {
    /// `*.repair` DSL text.
    Repair,
    /// The JSON form.
    Json,
}

/// Arguments of `vlamotor fmt`.
#[derive(Debug, Args)]
pub struct FmtArgs {
    /// Programs to format in place (`-` formats standard input to standard output).
    #[arg(required = true, value_name = "FILE")]
    pub files: Vec<PathBuf>,
    /// Do not write; exit 1 and list the files that are not formatted.
    #[arg(long)]
    pub check: bool,
    /// Convert: with one file print the converted program, with several write each beside
    /// its input with the new extension.
    #[arg(long, value_enum, value_name = "FORM")]
    pub to: Option<Target>,
    /// With `--to` and several files: replace a converted file that already exists with
    /// different content (refused otherwise, so a hand-written `a.json` is not lost).
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub skills: SkillsArgs,
}

/// Run `vlamotor fmt`.
pub fn run(args: FmtArgs) -> Result<Outcome> {
    Paths::new()
        .read_all("FILE", &args.files)
        .read_dirs("--skills", &args.skills.dirs)
        .check()?;
    let (registry, _) = args.skills.load()?;
    let mut outcome = Outcome::Ok;
    for path in &args.files {
        let text = read_text(path, MAX_PROGRAM_BYTES)?;
        let name = path.display().to_string();
        let form = detect_form(&name, &text);
        let read = read_program(&text, form);
        let Some(program) = read.program.filter(|_| !has_errors(&read.diagnostics)) else {
            err!(
                "{}",
                render_human(
                    &read.diagnostics,
                    Some(Source {
                        name: &name,
                        text: &text
                    }),
                    human_options()
                )
            );
            errln!("{name}: not formatted: fix the errors above first");
            outcome = Outcome::Findings;
            continue;
        };
        let target = args.to.unwrap_or(match form {
            Form::Dsl => Target::Repair,
            Form::Json => Target::Json,
        });
        let formatted = match target {
            Target::Repair => to_dsl(&program, &registry),
            Target::Json => {
                let json = to_json(&program, &registry).map_err(|e| miette!("{name}: {e}"))?;
                let mut s = serde_json::to_string_pretty(&json).into_diagnostic()?;
                s.push('\n');
                s
            }
        };
        let converting = match target {
            Target::Repair => form != Form::Dsl,
            Target::Json => form != Form::Json,
        };
        if args.check {
            if formatted != text && !converting {
                outln!("{name}");
                outcome = Outcome::Findings;
            }
            continue;
        }
        if path == Path::new("-") || (converting && args.files.len() == 1) {
            out!("{formatted}");
        } else {
            let out = if converting {
                path.with_extension(match target {
                    Target::Repair => "repair",
                    Target::Json => "json",
                })
            } else {
                path.clone()
            };
            if converting && !args.force {
                refuse_to_replace(&out, &formatted, &name)?;
            }
            if formatted != text || converting {
                write_atomic(&out, formatted.as_bytes())?;
            }
        }
    }
    Ok(outcome)
}

/// Refuse to write the conversion of `input` to `out` when something else is already there:
/// the file beside the input may be hand-written, and a conversion is not meant to destroy
/// it. The same content is no loss, so rerunning a conversion stays possible.
fn refuse_to_replace(out: &Path, formatted: &str, input: &str) -> Result<()> {
    // `symlink_metadata`, so a dangling link or a folder counts as taken too.
    if out.symlink_metadata().is_err() {
        return Ok(());
    }
    if std::fs::read(out).is_ok_and(|old| old == formatted.as_bytes()) {
        return Ok(());
    }
    Err(miette!(
        help = "pass --force to replace it, or move it away first",
        "{input}: converting would replace {}, which already exists with other content",
        out.display()
    ))
}
