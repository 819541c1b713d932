//! `vlamotor schema --of`: every file format's schema accepts the files vlamotor really
//! writes (a small pipeline's folders, a JSONL export, the repository's examples and assets)
//! and refuses them changed (an unknown field where the reader refuses one, a wrong type);
//! the scene document's example is a scene `vlamotor check` accepts.

mod cli_support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use cli_support::vlamotor;

/// The schema `vlamotor schema --of name` prints.
fn schema(name: &str) -> Value {
    cli_support::json_ok(&["schema", "--of", name])
}

fn validator(name: &str) -> jsonschema::Validator {
    jsonschema::validator_for(&schema(name))
        .unwrap_or_else(|e| panic!("the `{name}` schema does not compile: {e}"))
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `value` (from `origin`) is valid under `v` and read by vlamotor; a copy with a wrong type
/// is refused by both; a copy with an unknown field is refused by both where the reader
/// refuses unknown fields, and taken by both where it does not.
fn assert_valid_and_mutants_not(
    name: &str,
    v: &jsonschema::Validator,
    origin: &str,
    value: &Value,
) {
    let errors: Vec<String> = v.iter_errors(value).map(|e| e.to_string()).collect();
    assert!(errors.is_empty(), "{origin} under `{name}`: {errors:#?}");
    let Some(object) = value.as_object() else {
        // A list (the bench problems): its first element changed.
        assert!(value.as_array().is_some_and(|a| !a.is_empty()), "{origin}");
        let mut bad = value.clone();
        bad[0] = json!(7);
        assert!(
            !v.is_valid(&bad),
            "{origin}: a number for an element passes"
        );
        return;
    };
    let schema = schema_of(name);
    if let Some(takes) = reader_takes(name, value) {
        assert!(
            takes,
            "{origin}: vlamotor does not read it back as `{name}`"
        );
    }
    // An unknown field: refused where the schema closes the object, and then by the reader
    // too; taken by both where it is open.
    let mut unknown = value.clone();
    unknown["surely_not_a_field"] = json!(1);
    let closed = schema["additionalProperties"] == json!(false);
    assert_eq!(
        v.is_valid(&unknown),
        !closed,
        "{origin}: an unknown field under `{name}`"
    );
    if let Some(takes) = reader_takes(name, &unknown) {
        assert_eq!(
            takes, !closed,
            "{origin}: the reader and the `{name}` schema disagree on an unknown field"
        );
    }
    // The first required field (else the first field), given a value of another JSON type.
    let required = schema["required"].as_array().cloned().unwrap_or_default();
    let fields = required
        .iter()
        .filter_map(Value::as_str)
        .chain(object.keys().map(String::as_str));
    let field = fields
        .into_iter()
        .find(|f| object.contains_key(*f) && schema["properties"][*f] != json!(true))
        .unwrap_or_else(|| panic!("{origin}: no field of `{name}` to change"));
    let mut bad = value.clone();
    bad[field] = if value[field].is_string() {
        json!(7)
    } else {
        json!("seven")
    };
    assert!(
        !v.is_valid(&bad),
        "{origin}: `{field}` of the wrong type passes `{name}`"
    );
    assert_ne!(
        reader_takes(name, &bad),
        Some(true),
        "{origin}: the reader takes `{field}` of the wrong type"
    );
}

/// Whether vlamotor's own reader of `name` takes `value`, for the formats whose reader the
/// test can call.
fn reader_takes(name: &str, value: &Value) -> Option<bool> {
    use vlamotor::{agent, campaign, pipeline};
    let text = value.to_string();
    let of = |v: &Value| v.clone();
    Some(match name {
        "scene" => vlamotor::scene::Scene::from_json_str(&text, "t").is_ok(),
        "record" => campaign::record::RunRecord::from_json_str(&text).is_ok(),
        "error-record" => campaign::record::ErrorRecord::from_json_str(&text).is_ok(),
        "trace" => campaign::trace::EpisodeTrace::from_json_str(&text).is_ok(),
        "state" => vlamotor::sim::SimState::from_json_str(&text).is_ok(),
        "repair" => agent::repair::RepairRecord::from_json_str(&text).is_ok(),
        "report" => vlamotor::report::from_json(&text).is_ok(),
        "pool" => serde_json::from_value::<campaign::generate::PoolIndex>(of(value)).is_ok(),
        "campaign" => serde_json::from_value::<campaign::record::CampaignInfo>(of(value)).is_ok(),
        "stage" => serde_json::from_value::<pipeline::stage::StageRecord>(of(value)).is_ok(),
        "weights" => serde_json::from_value::<campaign::learned::Weights>(of(value)).is_ok(),
        "dataset-meta" => {
            serde_json::from_value::<campaign::learned::DatasetMeta>(of(value)).is_ok()
        }
        "dataset-spec" => {
            serde_json::from_value::<vlamotor::export::dataset::DatasetSpec>(of(value)).is_ok()
        }
        "catalog" => serde_json::from_value::<vlamotor::sim::catalog::Catalog>(of(value)).is_ok(),
        "ids" => agent::folder::IdsFile::from_json_str(&text).is_ok(),
        _ => return None,
    })
}

/// The schemas, fetched once per name.
fn schema_of(name: &str) -> Value {
    use std::sync::{Mutex, OnceLock};
    static CACHE: OnceLock<Mutex<BTreeMap<String, Value>>> = OnceLock::new();
    let cache = CACHE.get_or_init(Default::default);
    if let Some(s) = cache.lock().unwrap().get(name) {
        return s.clone();
    }
    let s = schema(name);
    cache.lock().unwrap().insert(name.to_string(), s.clone());
    s
}

fn files_under(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let path = entry.path();
        if path.is_dir() {
            files_under(&path, out);
        } else {
            out.push(path);
        }
    }
}

/// The format of a file of a pipeline's work folder, by its name.
fn format_of(path: &Path) -> Option<&'static str> {
    let name = path.file_name()?.to_str()?;
    let by_suffix = [
        (".scene.json", "scene"),
        (".run.json", "record"),
        (".error.json", "error-record"),
        (".episode.json", "trace"),
        (".repair.json", "repair"),
        (".training.json", "training-log"),
    ];
    if let Some((_, f)) = by_suffix.iter().find(|(s, _)| name.ends_with(s)) {
        return Some(f);
    }
    Some(match name {
        "index.json" => "pool",
        "campaign.json" => "campaign",
        "stage.json" => "stage",
        "weights.json" => "weights",
        "meta.json" => "dataset-meta",
        "vlamotor.json" => "dataset-spec",
        "report.json" => "report",
        "selected.json" => "selected",
        "evaluation.json" => "evaluation",
        _ => return None,
    })
}

#[test]
fn the_list_names_every_format_once() {
    let out = vlamotor(&["schema", "--of", "list"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    insta::assert_snapshot!("schema_of_list", text);
    let again = vlamotor(&["schema", "--list"]);
    assert_eq!(String::from_utf8(again.stdout).unwrap(), text);
    // Every listed name prints a schema that compiles.
    let names: Vec<&str> = text
        .lines()
        .filter(|l| !l.starts_with(' '))
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert!(names.len() >= 20, "{names:?}");
    for name in names {
        validator(name);
    }
}

#[test]
fn the_program_form_is_the_plain_schema_command_and_names_are_checked() {
    assert_eq!(
        cli_support::json_ok(&["schema"]),
        schema("program"),
        "--of program is `vlamotor schema` unchanged"
    );
    assert_eq!(
        cli_support::json_ok(&["schema", "--profile", "portable"]),
        cli_support::json_ok(&["schema", "--of", "program", "--profile", "portable"]),
    );
    let out = vlamotor(&["schema", "--of", "recrd"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = cli_support::stderr(&out);
    assert!(stderr.contains("did you mean `record`"), "{stderr}");
    let out = vlamotor(&[
        "schema",
        "--of",
        "scene",
        "--scene",
        &cli_support::example("put_on/coke_can_on_plate.scene.json"),
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "--scene shapes the program only"
    );
    let help = String::from_utf8(vlamotor(&["schema", "--help"]).stdout).unwrap();
    assert!(
        help.contains("--of") && help.contains("docs/scene-format.md"),
        "{help}"
    );
}

#[test]
fn the_repository_files_match_their_schemas() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut scenes = Vec::new();
    files_under(&root.join("examples"), &mut scenes);
    scenes.retain(|p| p.to_string_lossy().ends_with(".scene.json"));
    assert!(scenes.len() >= 4, "{scenes:?}");
    let v = validator("scene");
    for path in &scenes {
        assert_valid_and_mutants_not("scene", &v, &path.display().to_string(), &read_json(path));
    }
    for (name, file) in [
        ("catalog", "assets/objects.json"),
        ("weights", "assets/learned_policy.json"),
        ("bench-plan", "benches/problems/tabletop_plan.json"),
    ] {
        assert_valid_and_mutants_not(name, &validator(name), file, &read_json(&root.join(file)));
    }
    // A shape refuses unknown fields inside its variant too.
    let mut scene = read_json(&scenes[0]);
    let shape = scene["objects"][0]["shape"].as_object_mut().unwrap();
    let (_, inner) = shape.iter_mut().next().unwrap();
    inner["radius_cm"] = json!(3);
    assert!(
        !v.is_valid(&scene),
        "an unknown field inside a shape passes"
    );
    // The key maps a user writes.
    let keys = json!({"image": "observation/image", "state": "observation/state",
                      "state_layout": "libero", "prompt": "prompt"});
    assert_valid_and_mutants_not("obs-keys", &validator("obs-keys"), "obs keys", &keys);
    let keys = json!({"state": "state", "environment_state": "env", "action": "actions",
                      "cameras": {"front": "image"}});
    assert_valid_and_mutants_not(
        "export-keys",
        &validator("export-keys"),
        "export keys",
        &keys,
    );
}

/// The one fenced block of `lang` in the document after `heading`.
fn fenced_after(doc: &str, heading: &str, lang: &str) -> String {
    let at = doc
        .find(heading)
        .unwrap_or_else(|| panic!("no `{heading}`"));
    let open = format!("```{lang}\n");
    let rest = &doc[at..];
    let start = rest
        .find(&open)
        .unwrap_or_else(|| panic!("no ```{lang} block"))
        + open.len();
    let len = rest[start..].find("```").unwrap();
    rest[start..start + len].to_string()
}

#[test]
fn the_scene_document_example_is_a_scene_vlamotor_checks() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let doc = std::fs::read_to_string(root.join("docs/scene-format.md")).unwrap();
    let scene_text = fenced_after(&doc, "## A complete example", "json");
    let scene: Value = serde_json::from_str(&scene_text).expect("the example is JSON");
    assert_valid_and_mutants_not(
        "scene",
        &validator("scene"),
        "the document's example",
        &scene,
    );
    // The library reads it, and finds nothing implausible in it.
    let parsed = vlamotor::scene::Scene::from_json_str(&scene_text, "docs/scene-format.md")
        .expect("the example is a valid scene");
    assert!(vlamotor::sim::scene_warnings(&parsed).is_empty());

    let dir = tempfile::tempdir().unwrap();
    let scene_path = dir.path().join("can.scene.json");
    let program_path = dir.path().join("can.repair");
    std::fs::write(&scene_path, &scene_text).unwrap();
    // The unlabelled block after the JSON one is the program.
    let after_json = &doc[doc.find(&scene_text).unwrap() + scene_text.len()..];
    let program_start = after_json.find("```\n").unwrap() + 4;
    let program_start = program_start + after_json[program_start..].find("```\n").unwrap() + 4;
    let program_len = after_json[program_start..].find("```").unwrap();
    let program_text = &after_json[program_start..program_start + program_len];
    assert!(program_text.starts_with("task put_on"), "{program_text}");
    std::fs::write(&program_path, program_text).unwrap();
    let out = vlamotor(&[
        "check",
        program_path.to_str().unwrap(),
        "--scene",
        scene_path.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        cli_support::stderr(&out)
    );
}

#[test]
fn every_file_a_small_pipeline_writes_matches_its_schema() {
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    let out = vlamotor(&[
        "pipeline",
        "-o",
        work.to_str().unwrap(),
        "--quick",
        "--tasks",
        "pick_up",
        "--train-count",
        "2",
        "--pool-count",
        "4",
        "--unseen-count",
        "2",
        "--repeats",
        "1",
        "--budget",
        "50%",
        "--jobs",
        "2",
        "--examples",
        "1",
    ]);
    assert!(out.status.success(), "{}", cli_support::stderr(&out));
    let mut files = Vec::new();
    files_under(&work, &mut files);
    let mut seen: BTreeMap<&str, usize> = BTreeMap::new();
    let mut validators: BTreeMap<&str, jsonschema::Validator> = BTreeMap::new();
    for path in &files {
        let Some(name) = format_of(path) else {
            continue;
        };
        let v = validators.entry(name).or_insert_with(|| validator(name));
        let origin = path.strip_prefix(&work).unwrap().display().to_string();
        assert_valid_and_mutants_not(name, v, &origin, &read_json(path));
        *seen.entry(name).or_default() += 1;
    }
    for name in [
        "scene",
        "pool",
        "campaign",
        "record",
        "trace",
        "repair",
        "stage",
        "weights",
        "training-log",
        "dataset-meta",
        "dataset-spec",
        "report",
        "selected",
        "evaluation",
    ] {
        assert!(
            seen.contains_key(name),
            "no `{name}` file in the pipeline's folders: {seen:?}"
        );
    }
    assert_eq!(seen["stage"], 12, "one stage.json per stage");

    // Unknown fields deep inside a trace, where its reader refuses them too.
    let trace_path = files
        .iter()
        .find(|p| p.to_string_lossy().ends_with(".episode.json"))
        .unwrap();
    let trace = read_json(trace_path);
    let v = &validators["trace"];
    for pointer in [
        "/frames/0",
        "/start_state",
        "/final_state/objects/0",
        "/scene/objects/0/pose",
    ] {
        let mut bad = trace.clone();
        bad.pointer_mut(pointer).unwrap()["surely_not_a_field"] = json!(1);
        assert!(
            !v.is_valid(&bad),
            "an unknown field at {pointer} passes `trace`"
        );
        assert_eq!(reader_takes("trace", &bad), Some(false), "{pointer}");
    }
    // A trace's final state is what `run --save-state` writes.
    let v = validator("state");
    assert_valid_and_mutants_not("state", &v, "a final state", &trace["final_state"]);

    // What `select --output` writes is a `selection`, and both it and the pipeline's own
    // `selected.json` are ids files that `repair --ids` takes.
    let selection_path = dir.path().join("selection.json");
    let out = vlamotor(&[
        "select",
        work.join("runs").to_str().unwrap(),
        "--train",
        work.join("policy").join("dataset").to_str().unwrap(),
        "--budget",
        "2",
        "--output",
        selection_path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", cli_support::stderr(&out));
    let selection = read_json(&selection_path);
    assert_valid_and_mutants_not(
        "selection",
        &validator("selection"),
        "select --output",
        &selection,
    );
    let ids = validator("ids");
    let selected = read_json(&work.join("selection").join("selected.json"));
    for (origin, value) in [
        ("select --output", &selection),
        ("selected.json", &selected),
    ] {
        assert!(ids.is_valid(value), "{origin} is not an `ids` file");
        assert_eq!(reader_takes("ids", value), Some(true), "{origin}");
    }
    let first_id = selection["selected"][0]["id"].clone();
    for good in [json!([first_id]), json!([{"id": first_id}]), json!([])] {
        assert!(ids.is_valid(&good), "{good}");
        assert_eq!(reader_takes("ids", &good), Some(true), "{good}");
    }
    for bad in [json!({}), json!("a"), json!([1]), json!({"selected": "a"})] {
        assert!(!ids.is_valid(&bad), "{bad} passes `ids`");
        assert_eq!(reader_takes("ids", &bad), Some(false), "{bad}");
    }
    let out = vlamotor(&[
        "repair",
        work.join("runs").to_str().unwrap(),
        "--ids",
        selection_path.to_str().unwrap(),
        "--planner",
        "builtin",
        "-o",
        dir.path().join("repairs").to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "repair --ids on select's output: {}",
        cli_support::stderr(&out)
    );

    // A JSONL export of the repairs: its info, episode lines and statistics.
    let jsonl = dir.path().join("jsonl");
    let out = vlamotor(&[
        "export",
        work.join("repairs").to_str().unwrap(),
        work.join("runs").to_str().unwrap(),
        "--format",
        "jsonl",
        "--cameras",
        "none",
        "-o",
        jsonl.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", cli_support::stderr(&out));
    let info = read_json(&jsonl.join("info.json"));
    assert_valid_and_mutants_not("jsonl-info", &validator("jsonl-info"), "info.json", &info);
    let stats = read_json(&jsonl.join("stats.json"));
    let v = validator("jsonl-stats");
    assert!(v.is_valid(&stats), "stats.json: {stats}");
    let mut bad = stats.clone();
    let (_, first) = bad.as_object_mut().unwrap().iter_mut().next().unwrap();
    first["mean"] = json!("high");
    assert!(!v.is_valid(&bad), "a text mean passes `jsonl-stats`");
    let v = validator("jsonl-episode");
    let episodes = std::fs::read_to_string(jsonl.join("episodes.jsonl")).unwrap();
    assert!(episodes.lines().count() >= 1);
    for (i, line) in episodes.lines().enumerate() {
        let line: Value = serde_json::from_str(line).unwrap();
        assert_valid_and_mutants_not(
            "jsonl-episode",
            &v,
            &format!("episodes.jsonl:{}", i + 1),
            &line,
        );
    }
}

#[test]
fn a_case_a_policy_server_could_not_serve_leaves_an_error_record_of_its_schema() {
    let dir = tempfile::tempdir().unwrap();
    let pool = dir.path().join("pool");
    let runs = dir.path().join("runs");
    cli_support::generate_pool(&pool, "pick_up", 1, 3, "wide");
    // Nothing listens on the discard port: the case errors at once.
    let out = vlamotor(&[
        "test",
        pool.to_str().unwrap(),
        "--policy",
        "openvla+http://127.0.0.1:9/act",
        "-o",
        runs.to_str().unwrap(),
    ]);
    assert!(out.status.code().is_some(), "{}", cli_support::stderr(&out));
    let path = runs.join("pick_up_00000.error.json");
    assert!(path.is_file(), "{}", cli_support::stderr(&out));
    let v = validator("error-record");
    assert_valid_and_mutants_not("error-record", &v, "the error record", &read_json(&path));
    let v = validator("campaign");
    assert_valid_and_mutants_not(
        "campaign",
        &v,
        "campaign.json",
        &read_json(&runs.join("campaign.json")),
    );
}
