//! `vlamotor snapshot`: the snapshots of `examples/user_skill/` pass; a changed default of
//! the user skill shows as a diff that names the step and the value that moved, and
//! `--accept` makes it pass again; the files are in insta's format (read back by insta);
//! one bad program is reported without stopping the others.

mod cli_support;

use std::path::{Path, PathBuf};

use cli_support::{json, stderr, vlamotor};

const EXAMPLE: &str = "examples/user_skill";
const SKILLS: &str = "examples/user_skill/skills";
const SNAPSHOT: &str = "examples/user_skill/programs/snapshots/can_on_plate.snap";
const PHYSICS_SNAPSHOT: &str = "examples/user_skill/programs/snapshots/can_on_plate.physics.snap";

fn temp_dir(name: &str) -> PathBuf {
    cli_support::temp_dir("snapshot", name)
}

fn stdout(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// A scratch copy of the example, laid out as in the repository so the program's
/// `# scene:` line still finds the scene.
fn scratch_example(name: &str) -> PathBuf {
    let root = temp_dir(name);
    copy_dir(Path::new(EXAMPLE), &root.join("user_skill"));
    std::fs::create_dir_all(root.join("put_on")).unwrap();
    std::fs::copy(
        "examples/put_on/coke_can_on_plate.scene.json",
        root.join("put_on/coke_can_on_plate.scene.json"),
    )
    .unwrap();
    root
}

/// The changed lines of a unified diff, without the file headers.
fn changed_lines(diff: &str) -> Vec<&str> {
    diff.lines()
        .filter(|l| {
            (l.starts_with('-') || l.starts_with('+'))
                && !l.starts_with("---")
                && !l.starts_with("+++")
        })
        .collect()
}

#[test]
fn the_examples_snapshots_pass() {
    let o = vlamotor(&[
        "snapshot",
        EXAMPLE,
        "--skills",
        SKILLS,
        "--physics",
        "--format",
        "json",
    ]);
    let v = json(&o);
    assert_eq!(o.status.code(), Some(0), "{v:#}\n{}", stderr(&o));
    let programs = v["programs"].as_array().unwrap();
    assert_eq!(programs.len(), 1, "{v:#}");
    assert_eq!(
        programs[0]["program"],
        "examples/user_skill/programs/can_on_plate.repair"
    );
    assert_eq!(programs[0]["status"], "ok");
    assert!(programs[0]["diff"].is_null());
    let kinds: Vec<(&str, &str)> = programs[0]["snapshots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (s["kind"].as_str().unwrap(), s["status"].as_str().unwrap()))
        .collect();
    assert_eq!(kinds, [("plan", "ok"), ("physics", "ok")]);
    assert_eq!(v["summary"]["ok"], 1);
    assert!(!Path::new(&format!("{SNAPSHOT}.new")).exists());
    // The human form says the same in one line per program and a summary.
    let o = vlamotor(&["snapshot", EXAMPLE, "--skills", SKILLS]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(
        stdout(&o),
        "examples/user_skill/programs/can_on_plate.repair: ok\n1 program: 1 ok, 0 new, 0 changed, 0 errors\n"
    );
}

#[test]
fn a_snapshot_is_in_insta_format() {
    for (path, expression) in [
        (SNAPSHOT, "grounded plan"),
        (PHYSICS_SNAPSHOT, "physics outcome"),
    ] {
        let bytes = std::fs::read(path).unwrap();
        let text = String::from_utf8(bytes).unwrap();
        assert!(!text.contains('\r'), "{path}: LF line endings only");
        assert!(text.starts_with("---\n"), "{path}");
        assert!(text.ends_with('\n') && !text.ends_with("\n\n"), "{path}");
        // insta's own reader takes it, header and body.
        let snap = insta::Snapshot::from_file(Path::new(path)).unwrap();
        assert_eq!(snap.metadata().source(), Some("../can_on_plate.repair"));
        assert_eq!(snap.metadata().expression(), Some(expression));
        assert!(
            snap.metadata()
                .description()
                .is_some_and(|d| d.contains("coke_can_on_plate.scene.json")),
            "{:?}",
            snap.metadata()
        );
        let body = text.splitn(3, "---\n").nth(2).unwrap();
        let contents = snap.contents().as_text().unwrap().to_string();
        assert_eq!(contents, body.trim_end(), "{path}");
        assert!(contents.starts_with("step 1 change_gripper_width: ok\n"));
    }
}

#[test]
fn a_changed_default_names_the_step_and_the_value_that_moved() {
    let root = scratch_example("default");
    let example = root.join("user_skill");
    let skills = example.join("skills");
    let (example_s, skills_s) = (example.to_str().unwrap(), skills.to_str().unwrap());
    let skill_file = skills.join("place_and_release.skill");
    let skill = std::fs::read_to_string(&skill_file).unwrap();
    let changed = skill.replace(
        "retreat: length = 10 cm in 2 cm..30 cm",
        "retreat: length = 15 cm in 2 cm..30 cm",
    );
    assert_ne!(changed, skill);
    std::fs::write(&skill_file, changed).unwrap();
    let snap = example.join("programs/snapshots/can_on_plate.snap");
    let review = example.join("programs/snapshots/can_on_plate.snap.new");
    let before = std::fs::read_to_string(&snap).unwrap();

    let o = vlamotor(&[
        "snapshot", example_s, "--skills", skills_s, "--format", "json",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let v = json(&o);
    let program = &v["programs"][0];
    assert_eq!(program["status"], "changed", "{v:#}");
    let diff = program["diff"].as_str().unwrap();
    // The hunk names the step; the lines that moved are the release's retreat, 5 cm higher.
    assert!(diff.contains("@@ step 4 place_and_release: ok\n"), "{diff}");
    let lines = changed_lines(diff);
    assert!(
        lines.contains(&"-    tcp position: 499.9, -160.0, 227.0 mm")
            && lines.contains(&"+    tcp position: 499.9, -160.0, 277.0 mm"),
        "{diff}"
    );
    assert!(
        lines
            .iter()
            .all(|l| !l.contains("tcp position") || l.contains("27")),
        "only the retreat's target moves: {diff}"
    );
    // The snapshot is untouched; the new plan waits for review beside it.
    assert_eq!(std::fs::read_to_string(&snap).unwrap(), before);
    let pending = insta::Snapshot::from_file(&review).unwrap();
    assert!(
        pending
            .contents()
            .as_text()
            .unwrap()
            .to_string()
            .contains("277.0 mm")
    );

    // For people: the same diff on stdout, file headers first.
    let o = vlamotor(&["snapshot", example_s, "--skills", skills_s]);
    assert_eq!(o.status.code(), Some(1));
    let out = stdout(&o);
    assert!(
        out.contains("can_on_plate.repair: changed (wrote "),
        "{out}"
    );
    assert!(
        out.contains("--- ")
            && out.contains("+++ ")
            && out.contains("+    tcp position: 499.9, -160.0, 277.0 mm"),
        "{out}"
    );

    // Accepting makes it the snapshot, and then it passes.
    let o = vlamotor(&["snapshot", example_s, "--skills", skills_s, "--accept"]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    assert!(!review.exists());
    assert!(std::fs::read_to_string(&snap).unwrap().contains("277.0 mm"));
    let o = vlamotor(&[
        "snapshot", example_s, "--skills", skills_s, "--format", "json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(json(&o)["programs"][0]["status"], "ok");

    // One unit of the last digit is another machine's rounding; two units are a change.
    let accepted = std::fs::read_to_string(&snap).unwrap();
    for (to, status, code) in [("277.1 mm", "ok", 0), ("277.2 mm", "changed", 1)] {
        std::fs::write(&snap, accepted.replace("277.0 mm", to)).unwrap();
        let o = vlamotor(&[
            "snapshot", example_s, "--skills", skills_s, "--format", "json",
        ]);
        assert_eq!(o.status.code(), Some(code), "{to}");
        assert_eq!(json(&o)["programs"][0]["status"], status, "{to}");
    }
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_bad_program_is_reported_and_the_others_still_run() {
    let root = temp_dir("bad");
    // A good program with its scene beside it under its name.
    let good = root.join("good");
    std::fs::create_dir_all(&good).unwrap();
    std::fs::copy(
        "examples/pick_up/cube.scene.json",
        good.join("missed_cube.scene.json"),
    )
    .unwrap();
    std::fs::copy(
        "examples/pick_up/missed_cube.repair",
        good.join("missed_cube.repair"),
    )
    .unwrap();
    // Another, with the only scene of its folder.
    let only = root.join("only");
    std::fs::create_dir_all(&only).unwrap();
    std::fs::copy(
        "examples/pick_up/cube.scene.json",
        only.join("cube.scene.json"),
    )
    .unwrap();
    std::fs::write(
        only.join("pick.repair"),
        "task pick_up(red_cube)\nretry_grasp(red_cube)\n",
    )
    .unwrap();
    // The same, naming an object the scene does not have, in JSON with its scene beside it.
    std::fs::copy(
        "examples/pick_up/cube.scene.json",
        good.join("ghost.scene.json"),
    )
    .unwrap();
    std::fs::write(
        good.join("ghost.json"),
        r#"{"task": {"kind": "pick_up", "object": "blue_cube"},
            "steps": [{"step": 1, "skill": "relocalize_object", "arguments": {"object": "blue_cube"}}]}"#,
    )
    .unwrap();
    // A program with no scene at all.
    let lost = root.join("lost");
    std::fs::create_dir_all(&lost).unwrap();
    std::fs::write(lost.join("alone.repair"), "relocalize_object(red_cube)\n").unwrap();
    let r = root.to_str().unwrap();

    let o = vlamotor(&["snapshot", r, "--format", "json"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let v = json(&o);
    let statuses: Vec<(String, &str)> = v["programs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let name = Path::new(p["program"].as_str().unwrap())
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned();
            (name, p["status"].as_str().unwrap())
        })
        .collect();
    assert_eq!(
        statuses,
        [
            ("ghost.json".to_string(), "error"),
            ("missed_cube.repair".to_string(), "new"),
            ("alone.repair".to_string(), "error"),
            ("pick.repair".to_string(), "new"),
        ],
        "{v:#}"
    );
    let ghost = &v["programs"][0];
    assert!(
        ghost["diagnostics"]
            .as_array()
            .unwrap()
            .iter()
            .any(|d| d["code"] == "unknown-object"),
        "{ghost:#}"
    );
    assert!(
        v["programs"][2]["error"]
            .as_str()
            .is_some_and(|e| e.contains("has no scene")),
        "{v:#}"
    );
    assert_eq!(v["summary"]["new"], 2);
    assert_eq!(v["summary"]["error"], 2);
    assert!(good.join("snapshots/missed_cube.snap.new").exists());
    assert!(!good.join("snapshots/ghost.snap.new").exists());

    // For people: the usual diagnostics on stderr, with what to do.
    let o = vlamotor(&["snapshot", r]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("unknown-object") && err.contains("blue_cube"),
        "{err}"
    );
    assert!(err.contains("# scene: PATH"), "{err}");
    // Accepting the good one does not make the bad ones pass.
    let o = vlamotor(&["snapshot", r, "--accept"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(good.join("snapshots/missed_cube.snap").exists());
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_missing_folder_is_a_usage_error() {
    let o = vlamotor(&["snapshot", "no/such/folder"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("neither a folder nor a program"),
        "{}",
        stderr(&o)
    );
}
