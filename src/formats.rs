//! Every JSON file format vlamotor reads or writes, and its JSON Schema (`vlamotor schema
//! --of NAME`).
//!
//! The schemas are derived with `schemars` from the very serde types that read and write the
//! files, so a schema cannot drift from the code: a field added to a type is in its schema at
//! the next build. A format vlamotor reads is described as the reader accepts it (the
//! deserialising side: a field with a default may be left out); a format it only writes is
//! described as written. This module sits at the top of the library because the types live in
//! every layer; it only lists them.
//!
//! The program form is here too, by name, though its schema is built from the skill registry
//! (`check::schema`), not derived.

use std::collections::BTreeMap;

use schemars::generate::SchemaSettings;
use schemars::{JsonSchema, SchemaGenerator};
use serde_json::Value;

/// One file format: a name for `--of`, the files that have it, and its schema.
#[derive(Debug, Clone, Copy)]
pub struct Format {
    /// The name `vlamotor schema --of` takes.
    pub name: &'static str,
    /// Where such files are found (a file name pattern, with the command that writes it).
    pub files: &'static str,
    /// What the file is, in one line.
    pub summary: &'static str,
    schema: fn() -> Value,
}

impl Format {
    /// The format's JSON Schema (draft 2020-12).
    pub fn schema(&self) -> Value {
        (self.schema)()
    }
}

/// How a schema describes its type: as read (defaults may be left out) or as written.
#[derive(Clone, Copy)]
enum Contract {
    Read,
    Written,
}

fn derived<T: JsonSchema>(contract: Contract) -> Value {
    let settings = match contract {
        Contract::Read => SchemaSettings::draft2020_12().for_deserialize(),
        Contract::Written => SchemaSettings::draft2020_12().for_serialize(),
    };
    let schema = SchemaGenerator::new(settings).into_root_schema_for::<T>();
    // A derived schema is plain JSON; turning it into a `Value` cannot fail.
    let mut schema = serde_json::to_value(schema).unwrap_or(Value::Null);
    plain_descriptions(&mut schema);
    schema
}

/// Descriptions come from doc comments: their intra-doc links (``[`Scene`]``) mean nothing
/// to a schema's reader, so they keep only the code span.
fn plain_descriptions(value: &mut Value) {
    match value {
        Value::Object(map) => {
            for (key, v) in map.iter_mut() {
                match v {
                    Value::String(text) if key == "description" => {
                        *text = text.replace("[`", "`").replace("`]", "`");
                    }
                    _ => plain_descriptions(v),
                }
            }
        }
        Value::Array(items) => items.iter_mut().for_each(plain_descriptions),
        _ => {}
    }
}

fn read<T: JsonSchema>() -> Value {
    derived::<T>(Contract::Read)
}

fn written<T: JsonSchema>() -> Value {
    derived::<T>(Contract::Written)
}

/// `stats.json` of a JSONL dataset: the statistics of each vector, by its key.
type JsonlStats = BTreeMap<String, crate::export::dataset::FeatureStats>;

/// Every format, in the order of a campaign: what a user writes first, what the commands
/// write after.
pub const FORMATS: &[Format] = &[
    Format {
        name: "scene",
        files: "*.scene.json (written by hand or by `generate`; the pool's cases)",
        summary: "A tabletop scene: table, robot placement, objects, task, camera, lighting.",
        schema: read::<crate::scene::Scene>,
    },
    Format {
        name: "program",
        files: "*.json programs (the JSON form of a .repair program)",
        summary: "A Repair program in JSON; built from the skill registry (--profile, --scene, --skills).",
        schema: program,
    },
    Format {
        name: "pool",
        files: "POOL/index.json (`generate`)",
        summary: "A pool's index: the generator's parameters and one entry per case.",
        schema: read::<crate::campaign::generate::PoolIndex>,
    },
    Format {
        name: "catalog",
        files: "assets/objects.json (embedded)",
        summary: "The object catalog `generate` draws from: kinds, shapes, masses, colours.",
        schema: read::<crate::sim::catalog::Catalog>,
    },
    Format {
        name: "bench-plan",
        files: "benches/problems/*.json (`bench plan --problems`)",
        summary: "Planning problems: a list of scene, start joints and goal (joints or a TCP pose).",
        schema: read::<Vec<crate::motion::bench::PlanProblem>>,
    },
    Format {
        name: "obs-keys",
        files: "a JSON file given to `--obs-keys` (policy servers)",
        summary: "Which observation keys a policy server expects, and the state layout.",
        schema: read::<crate::campaign::client::ObsKeys>,
    },
    Format {
        name: "export-keys",
        files: "a JSON file given to `export --keys`",
        summary: "The key names a dataset is written with: state, environment state, action, cameras.",
        schema: read::<crate::export::dataset::KeyMap>,
    },
    Format {
        name: "campaign",
        files: "RUNS/campaign.json (`test`, `demos`)",
        summary: "What a runs folder is a run of: the pool and its number of cases.",
        schema: read::<crate::campaign::record::CampaignInfo>,
    },
    Format {
        name: "record",
        files: "RUNS/<id>.run.json (`test`, `demos`)",
        summary: "The run record of one test case: result, sub-predicates, first action, TCP path.",
        schema: read::<crate::campaign::record::RunRecord>,
    },
    Format {
        name: "error-record",
        files: "RUNS/<id>.error.json (`test`, `demos`)",
        summary: "A case the policy or the simulator could not run, retried next time.",
        schema: read::<crate::campaign::record::ErrorRecord>,
    },
    Format {
        name: "trace",
        files: "RUNS/<id>.episode.json, REPAIRS/*.episode.json (`test`, `repair`)",
        summary: "An episode at the control rate: scene, frames, actions, start and final state.",
        schema: read::<crate::campaign::trace::EpisodeTrace>,
    },
    Format {
        name: "selected",
        files: "WORK/selection/selected.json (`pipeline`)",
        summary: "The tests the pipeline's selection picked for repair, with their uncertainty.",
        schema: written::<crate::pipeline::SelectedFile>,
    },
    Format {
        name: "selection",
        files: "the file `select --output FILE` writes",
        summary: "The tests `select` picked, how, from which inputs, and how long it took.",
        schema: written::<crate::select::SelectionReport>,
    },
    Format {
        name: "ids",
        files: "a file given to `repair --ids` (a list, or `select`'s output or `selected.json`)",
        summary: "Which cases to repair: a JSON list of case ids, or a document with a `selected` list.",
        schema: read::<crate::agent::folder::IdsFile>,
    },
    Format {
        name: "evaluation",
        files: "WORK/selection/evaluation.json (`pipeline`)",
        summary: "Selection strategies compared at the budget and along the budget curve.",
        schema: written::<crate::pipeline::EvaluationFile>,
    },
    Format {
        name: "state",
        files: "a saved simulation (`run --save-state`; read by `--state`, `--from-state`)",
        summary: "The simulator's state: time, arm joints, gripper, every object's pose and motion.",
        schema: read::<crate::sim::SimState>,
    },
    Format {
        name: "repair",
        files: "REPAIRS/<id>.repair.json (`repair`)",
        summary: "What the repair of one failed case kept: abstraction, attempts, program, demos.",
        schema: read::<crate::agent::repair::RepairRecord>,
    },
    Format {
        name: "weights",
        files: "weights.json (`train-policy`)",
        summary: "The built-in learned policy's weights and normalisation.",
        schema: read::<crate::campaign::learned::Weights>,
    },
    Format {
        name: "vision-config",
        files: "NAME.json beside NAME.safetensors, `--vision-config` (`train-policy --model vision`)",
        summary: "The vision policy's architecture: image side, channels, widths, vocabulary.",
        schema: read::<crate::campaign::vision::VisionConfig>,
    },
    Format {
        name: "training-log",
        files: "<weights>.training.json (`train-policy`)",
        summary: "How weights were trained: sources, options, loss per epoch.",
        schema: written::<crate::campaign::learned::TrainingLog<'static>>,
    },
    Format {
        name: "dataset-meta",
        files: "DATASET/meta.json (`train-policy --dataset`)",
        summary: "The training set's latents and actions: the weights they came from, the rows.",
        schema: read::<crate::campaign::learned::DatasetMeta>,
    },
    Format {
        name: "dataset-spec",
        files: "vlamotor.json of RLDS, meta/vlamotor.json of LeRobot datasets (`export`)",
        summary: "A dataset's own description: names, rate, cameras and key names.",
        schema: read::<crate::export::dataset::DatasetSpec>,
    },
    Format {
        name: "jsonl-info",
        files: "info.json of a JSONL dataset (`export --format jsonl`)",
        summary: "A JSONL dataset's spec, counts and tasks.",
        schema: read::<crate::export::jsonl::JsonlInfo>,
    },
    Format {
        name: "jsonl-episode",
        files: "each line of episodes.jsonl of a JSONL dataset (`export --format jsonl`)",
        summary: "One episode of a JSONL dataset: its task, its rows of steps.jsonl, provenance.",
        schema: read::<crate::export::jsonl::EpisodeLine>,
    },
    Format {
        name: "jsonl-stats",
        files: "stats.json of a JSONL dataset (`export --format jsonl`)",
        summary: "Per-component statistics of the state, environment state and action vectors.",
        schema: written::<JsonlStats>,
    },
    Format {
        name: "stage",
        files: "WORK/<stage>/stage.json (`pipeline`)",
        summary: "A pipeline stage's parameters digest and whether it finished.",
        schema: read::<crate::pipeline::stage::StageRecord>,
    },
    Format {
        name: "report",
        files: "WORK/report.json (`pipeline`, `report`)",
        summary: "The pipeline's report as data: overview, selection, repair, fine-tuning.",
        schema: read::<crate::report::PipelineReport>,
    },
];

/// The program form's schema as `vlamotor schema` prints it without flags: strict profile,
/// built-in skills, no scene.
fn program() -> Value {
    crate::check::schema::program_schema(
        &crate::skills::Registry::builtin(),
        crate::check::schema::Profile::Strict,
        None,
    )
}

/// The format called `name`.
pub fn find(name: &str) -> Option<&'static Format> {
    FORMATS.iter().find(|f| f.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_plain() {
        let mut names: Vec<&str> = FORMATS.iter().map(|f| f.name).collect();
        assert!(
            names
                .iter()
                .all(|n| n.chars().all(|c| c.is_ascii_lowercase() || c == '-'))
        );
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), FORMATS.len());
        assert!(
            find("list").is_none(),
            "`list` is the listing, not a format"
        );
    }

    #[test]
    fn every_derived_schema_is_draft_2020_12_and_names_its_type() {
        for format in FORMATS.iter().filter(|f| f.name != "program") {
            let schema = format.schema();
            assert_eq!(
                schema["$schema"], "https://json-schema.org/draft/2020-12/schema",
                "{}",
                format.name
            );
            assert!(schema["title"].is_string(), "{}: no title", format.name);
        }
    }

    /// The scene refuses unknown fields; its schema must say so at every level, including
    /// inside the shape's variants.
    #[test]
    fn the_scene_schema_closes_every_object() {
        let schema = find("scene").map(Format::schema).unwrap_or_default();
        let mut open = Vec::new();
        walk_objects(&schema, "", &mut open);
        assert!(
            open.is_empty(),
            "objects without additionalProperties: {open:?}"
        );
    }

    fn walk_objects(v: &Value, at: &str, open: &mut Vec<String>) {
        match v {
            Value::Object(map) => {
                if map.contains_key("properties") && map.get("additionalProperties").is_none() {
                    open.push(at.to_string());
                }
                for (k, child) in map {
                    walk_objects(child, &format!("{at}/{k}"), open);
                }
            }
            Value::Array(items) => {
                for (i, child) in items.iter().enumerate() {
                    walk_objects(child, &format!("{at}/{i}"), open);
                }
            }
            _ => {}
        }
    }

    #[test]
    fn descriptions_have_no_rustdoc_links() {
        for format in FORMATS {
            let text = format.schema().to_string();
            assert!(
                !text.contains("[`"),
                "{}: a description keeps an intra-doc link",
                format.name
            );
        }
    }
}
