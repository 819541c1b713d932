//! `vlamotor skills`, `vlamotor schema`, `vlamotor explain`: what the registry holds.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use miette::{Result, miette};
use serde_json::json;

use vlamotor::check::schema::{Profile, program_schema};
use vlamotor::diag::{Code, ErrorKind};
use vlamotor::formats::{self, FORMATS};
use vlamotor::skills::def::COVERS_DOC;
use vlamotor::skills::{Covers, Registry};
use vlamotor::task::TaskKind;

use super::Format;
use super::common::{SkillsArgs, load_scene};
use super::output::{Outcome, outln, print_json};

/// Arguments of `vlamotor skills`.
#[derive(Debug, Args)]
pub struct SkillsListArgs {
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
    #[command(flatten)]
    pub skills: SkillsArgs,
}

/// Run `vlamotor skills`.
pub fn list(args: SkillsListArgs) -> Result<Outcome> {
    let (registry, errors) = args.skills.load()?;
    match args.format {
        Format::Json => print_json(&registry_json(&registry))?,
        Format::Human => {
            for def in registry.iter() {
                outln!("{}", def.signature());
                outln!(
                    "    {} · covers {}{} · {}",
                    def.category.as_str(),
                    def.covers.names().join(", "),
                    implied_tasks(&def.covers),
                    def.summary()
                );
            }
            outln!("\n{}", textwrap(COVERS_DOC, 90));
        }
    }
    Ok(if errors {
        Outcome::Findings
    } else {
        Outcome::Ok
    })
}

/// The tasks a `covers` list implies beyond its own names, for the human listing: `covers
/// pick_up` reads ` (so every task)`, `covers pick_up, move_to` the same; nothing when the
/// list already says everything.
fn implied_tasks(covers: &Covers) -> &'static str {
    let named = match covers {
        Covers::All => return "",
        Covers::Tasks(t) => t.len(),
    };
    if covers.applicable_tasks().len() == TaskKind::ALL.len() && named < TaskKind::ALL.len() {
        " (so every task)"
    } else {
        ""
    }
}

/// The registry as JSON: name, category, parameters (types, units, ranges, defaults), covers
/// and the tasks it implies (`applies_to`), doc; `covers_doc` says what covers means.
fn registry_json(registry: &Registry) -> serde_json::Value {
    let skills: Vec<_> = registry
        .iter()
        .map(|def| {
            let params: Vec<_> = def
                .params
                .iter()
                .map(|p| {
                    json!({
                        "name": p.name,
                        "type": p.ty.to_string(),
                        "unit": p.ty.dimension().map(|d| d.si_symbol()),
                        "optional": p.optional,
                        "required": p.required(),
                        "default": p.default.as_ref().map(|d| d.to_json()),
                        "range": p.range.map(|r| json!([r.min, r.max])),
                    })
                })
                .collect();
            json!({
                "name": def.name.as_str(),
                "category": def.category.as_str(),
                "parameters": params,
                "covers": def.covers.names(),
                "applies_to": def
                    .covers
                    .applicable_tasks()
                    .iter()
                    .map(|t| t.as_str())
                    .collect::<Vec<_>>(),
                "requires": def.requires.iter().map(|a| a.to_string()).collect::<Vec<_>>(),
                "ensures": def.ensures.iter().map(|a| a.to_string()).collect::<Vec<_>>(),
                "doc": def.doc,
                "origin": def.origin,
            })
        })
        .collect();
    json!({"skills": skills, "covers_doc": COVERS_DOC})
}

/// Schema profiles on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Default)]
pub enum ProfileArg {
    /// OpenAI structured outputs (strict mode).
    #[default]
    Strict,
    /// Plain JSON Schema for other providers.
    Portable,
    /// Per-skill dispatch for precise validation errors.
    Validation,
}

/// Arguments of `vlamotor schema`.
#[derive(Debug, Args)]
#[command(
    after_help = "Without --of, the schema of the program form (`--of program`), built \
from the skill registry: --profile, --scene and --skills apply to it only. `--of list` names \
every file format vlamotor reads or writes; `--of NAME` prints that format's JSON Schema \
(draft 2020-12), derived from the types that read and write it. The scene format is \
documented field by field in docs/scene-format.md."
)]
pub struct SchemaArgs {
    /// The file format whose schema to print (`scene`, `record`, `pool`, …), or `list` to
    /// list them all.
    #[arg(long, value_name = "NAME", default_value = "program")]
    pub of: String,
    /// List the file formats (the same as `--of list`).
    #[arg(long, conflicts_with = "of")]
    pub list: bool,
    /// Which program schema to print.
    #[arg(long, value_enum, default_value_t)]
    pub profile: ProfileArg,
    /// Restrict the program's object parameters to this scene's object ids.
    #[arg(long, value_name = "SCENE")]
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub skills: SkillsArgs,
}

/// Run `vlamotor schema`.
pub fn schema(args: SchemaArgs) -> Result<Outcome> {
    if args.list || args.of == "list" {
        for format in FORMATS {
            outln!("{:14} {}", format.name, format.summary);
            outln!("{:14} {}", "", format.files);
        }
        return Ok(Outcome::Ok);
    }
    if args.of != "program" {
        let format = formats::find(&args.of).ok_or_else(|| {
            let hint = vlamotor::diag::did_you_mean(&args.of, FORMATS.iter().map(|f| f.name));
            miette!(
                help = if hint.is_empty() {
                    "`vlamotor schema --of list` names every format".to_string()
                } else {
                    format!("did you mean `{}`?", hint.join("`, `"))
                },
                "`{}` is not a file format of vlamotor",
                args.of
            )
        })?;
        if args.scene.is_some() || !args.skills.dirs.is_empty() {
            return Err(miette!(
                "--scene and --skills shape the program's schema only, not `{}`'s",
                format.name
            ));
        }
        print_json(&format.schema())?;
        return Ok(Outcome::Ok);
    }
    let (registry, errors) = args.skills.load()?;
    let scene = load_scene(args.scene.as_ref())?;
    let profile = match args.profile {
        ProfileArg::Strict => Profile::Strict,
        ProfileArg::Portable => Profile::Portable,
        ProfileArg::Validation => Profile::Validation,
    };
    print_json(&program_schema(&registry, profile, scene.as_ref()))?;
    Ok(if errors {
        Outcome::Findings
    } else {
        Outcome::Ok
    })
}

/// Arguments of `vlamotor explain`.
#[derive(Debug, Args)]
pub struct ExplainArgs {
    /// A diagnostic code such as `out-of-range`, or a runtime error signal such as
    /// `grasp-missed`; omit to list them all.
    pub code: Option<String>,
}

/// Run `vlamotor explain`.
pub fn explain(args: ExplainArgs) -> Result<Outcome> {
    let first_sentence = |text: &'static str| text.split(". ").next().unwrap_or("");
    match args.code {
        None => {
            outln!("Diagnostic codes (check, vlm-check):");
            for code in Code::ALL {
                outln!("  {:22} {}", code.as_str(), first_sentence(code.explain()));
            }
            outln!("\nRuntime error signals (run, test, repair):");
            for kind in ErrorKind::ALL {
                // Every paragraph opens with "A runtime error signal:"; the list says so once.
                let text = first_sentence(kind.explain());
                let text = text
                    .strip_prefix("A runtime error signal: ")
                    .unwrap_or(text);
                outln!("  {:22} {}", kind.as_str(), text);
            }
        }
        Some(text) => {
            let paragraph = vlamotor::diag::explain(&text).ok_or_else(|| {
                let names = Code::ALL
                    .iter()
                    .map(|c| c.as_str())
                    .chain(ErrorKind::ALL.iter().map(|k| k.as_str()));
                let hint = vlamotor::diag::did_you_mean(&text, names);
                miette!(
                    help = if hint.is_empty() {
                        "`vlamotor explain` lists every code and error signal".to_string()
                    } else {
                        format!("did you mean `{}`?", hint.join("`, `"))
                    },
                    "`{text}` is neither a diagnostic code nor a runtime error signal"
                )
            })?;
            outln!("{}\n\n{}", text, textwrap(paragraph, 90));
        }
    }
    Ok(Outcome::Ok)
}

fn textwrap(text: &str, width: usize) -> String {
    let mut out = String::new();
    let mut line = 0;
    for word in text.split_whitespace() {
        if line > 0 && line + 1 + word.len() > width {
            out.push('\n');
            line = 0;
        } else if line > 0 {
            out.push(' ');
            line += 1;
        }
        out.push_str(word);
        line += word.len();
    }
    out
}
