//! The language commands run as a user runs them: the built binary, real files, exit codes.

use std::path::PathBuf;
use std::process::Output;

mod cli_support;
use cli_support::{vlamotor, vlamotor_stdin};

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn temp_dir(name: &str) -> PathBuf {
    cli_support::temp_dir("cli", name)
}

#[test]
fn every_example_checks_against_its_scene() {
    for task in ["pick_up", "move_to", "put_on", "put_into"] {
        let dir = format!("examples/{task}");
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "repair") {
                let scene = std::fs::read_dir(&dir)
                    .unwrap()
                    .map(|e| e.unwrap().path())
                    .find(|p| p.to_string_lossy().ends_with(".scene.json"))
                    .unwrap();
                let o = vlamotor(&[
                    "check",
                    path.to_str().unwrap(),
                    "--scene",
                    scene.to_str().unwrap(),
                ]);
                assert!(
                    o.status.success(),
                    "{}: {}{}",
                    path.display(),
                    stdout(&o),
                    String::from_utf8_lossy(&o.stderr)
                );
            }
        }
    }
}

#[test]
fn check_exit_codes_and_json_shape() {
    let o = vlamotor(&[
        "check",
        "tests/corpus/err/missing_units.repair",
        "--format",
        "json",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["ok"], false);
    assert!(v["program"].is_null());
    let d = &v["diagnostics"][0];
    for key in [
        "code",
        "severity",
        "message",
        "path",
        "line",
        "column",
        "expected",
        "found",
        "suggestions",
        "help",
    ] {
        assert!(d.get(key).is_some(), "diagnostic lacks {key}: {d}");
    }
    assert_eq!(d["code"], "missing-unit");
    let o = vlamotor(&["check", "does/not/exist.repair"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("does/not/exist.repair"));
    let o = vlamotor(&["check"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn vlm_check_reads_stdin_and_prompts() {
    let answer = "Here you go:\n```json\n{\"steps\": [{\"step\": 1, \"skill\": \"retry_grasp\", \"arguments\": {\"object\": \"red_cube\"}},]}\n```";
    let o = vlamotor_stdin(
        &["vlm-check", "--task", "pick_up", "--format", "json"],
        answer.as_bytes(),
    );
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["ok"], true);
    assert_eq!(v["program"]["steps"][0]["skill"], "retry_grasp");
    assert!(
        v["diagnostics"]
            .as_array()
            .unwrap()
            .iter()
            .all(|d| d["code"] == "lenient-fix" && d["severity"] == "warning")
    );
    let o = vlamotor_stdin(
        &["vlm-check", "--strict", "--format", "json"],
        answer.as_bytes(),
    );
    assert_eq!(o.status.code(), Some(1));
    let o = vlamotor_stdin(&["vlm-check", "--format", "prompt"], b"release_object()\n");
    assert_eq!(o.status.code(), Some(1));
    let text = stdout(&o);
    assert!(text.starts_with("The program has 1 error"), "{text}");
    assert!(
        text.ends_with("Return the complete corrected program only.\n"),
        "{text}"
    );
}

#[test]
fn fmt_is_idempotent_and_converts() {
    let dir = temp_dir("fmt");
    let path = dir.join("p.repair");
    std::fs::write(
        &path,
        "task  pick_up( red_cube )\nretry_grasp( object: red_cube ,lift:5 cm)   #  up\n",
    )
    .unwrap();
    let p = path.to_str().unwrap();
    assert_eq!(vlamotor(&["fmt", "--check", p]).status.code(), Some(1));
    assert!(vlamotor(&["fmt", p]).status.success());
    let once = std::fs::read_to_string(&path).unwrap();
    assert_eq!(
        once, "task pick_up(red_cube)\n\nretry_grasp(red_cube, lift: 5 cm)  #  up\n",
        "comment text is kept as written"
    );
    assert!(vlamotor(&["fmt", p]).status.success());
    assert_eq!(std::fs::read_to_string(&path).unwrap(), once);
    assert!(vlamotor(&["fmt", "--check", p]).status.success());
    let o = vlamotor(&["fmt", "--to", "json", p]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["steps"][0]["arguments"]["lift"], 0.05);
    let json_path = dir.join("p.json");
    std::fs::write(&json_path, &o.stdout).unwrap();
    let back = vlamotor(&["fmt", "--to", "repair", json_path.to_str().unwrap()]);
    assert_eq!(stdout(&back), once);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn fmt_conversion_does_not_replace_an_existing_file_without_force() {
    let dir = temp_dir("fmt-force");
    let a = dir.join("a.repair");
    let b = dir.join("b.repair");
    std::fs::write(&a, "task pick_up(red_cube)\n\nretry_grasp(red_cube)\n").unwrap();
    std::fs::write(&b, "task pick_up(red_cube)\n\nrelease_object()\n").unwrap();
    let hand_written = "{\"hand\": \"written\"}\n";
    std::fs::write(dir.join("a.json"), hand_written).unwrap();
    let (pa, pb) = (a.to_str().unwrap(), b.to_str().unwrap());
    let o = vlamotor(&["fmt", "--to", "json", pa, pb]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("a.json") && err.contains("--force"), "{err}");
    assert_eq!(
        std::fs::read_to_string(dir.join("a.json")).unwrap(),
        hand_written
    );
    // The same content again is no loss: a rerun of a conversion is allowed.
    std::fs::remove_file(dir.join("a.json")).unwrap();
    assert!(vlamotor(&["fmt", "--to", "json", pa, pb]).status.success());
    let converted = std::fs::read_to_string(dir.join("a.json")).unwrap();
    assert!(vlamotor(&["fmt", "--to", "json", pa, pb]).status.success());
    assert_eq!(
        std::fs::read_to_string(dir.join("a.json")).unwrap(),
        converted
    );
    // --force replaces.
    std::fs::write(dir.join("a.json"), hand_written).unwrap();
    assert!(
        vlamotor(&["fmt", "--to", "json", "--force", pa, pb])
            .status
            .success()
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("a.json")).unwrap(),
        converted
    );
    // Formatting in place needs no --force.
    std::fs::write(&a, "task  pick_up( red_cube )\nretry_grasp( red_cube )\n").unwrap();
    assert!(vlamotor(&["fmt", pa]).status.success());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn user_skill_directory_extends_everything() {
    let dir = temp_dir("skills");
    std::fs::write(
        dir.join("push.skill"),
        "/// Push object A sideways by distance.\nskill push_object(object: object, distance: length = 5 cm in 0 cm..20 cm)\n  category motion\n  covers all\n{\n  move_to(approach(grasp_pose(object), left, 5 cm))\n  move_linear(offset(pose_of(object), 0 cm, distance, 0 cm))\n}\n",
    )
    .unwrap();
    let d = dir.to_str().unwrap();
    let o = vlamotor(&["skills", "--skills", d, "--format", "json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["skills"].as_array().unwrap().len(), 17);
    let o = vlamotor(&["schema", "--skills", d]);
    assert!(stdout(&o).contains("\"push_object\""));
    let prog = dir.join("p.repair");
    std::fs::write(&prog, "push_object(red_cube, distance: 25 cm)\n").unwrap();
    let o = vlamotor(&[
        "check",
        prog.to_str().unwrap(),
        "--skills",
        d,
        "--format",
        "json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["diagnostics"][0]["code"], "out-of-range");
    // A bad declaration is reported like a bad program, and the good skills still load.
    std::fs::write(
        dir.join("bad.skill"),
        "skill broken(x: objet)\n  category motion\n{ }\n",
    )
    .unwrap();
    let o = vlamotor(&["skills", "--skills", d]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("invalid-declaration") && err.contains("bad.skill"),
        "{err}"
    );
    assert!(stdout(&o).contains("push_object"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn explain_every_code() {
    for code in vlamotor::diag::Code::ALL {
        let o = vlamotor(&["explain", code.as_str()]);
        assert!(o.status.success());
        assert!(stdout(&o).starts_with(code.as_str()));
    }
    let o = vlamotor(&["explain", "out-of-rang"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("out-of-range"));
}

#[test]
fn explain_every_runtime_error_signal() {
    let list = stdout(&vlamotor(&["explain"]));
    for kind in vlamotor::exec::ErrorKind::ALL {
        let o = vlamotor(&["explain", kind.as_str()]);
        assert!(o.status.success(), "{kind}");
        let text = stdout(&o);
        assert!(text.starts_with(kind.as_str()), "{text}");
        assert!(text.contains("runtime error signal"), "{text}");
        assert!(
            list.contains(kind.as_str()),
            "`explain` does not list {kind}"
        );
    }
    let o = vlamotor(&["explain", "grasp-mised"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("grasp-missed"));
}

#[test]
fn skills_say_what_covers_means() {
    // The flagship put_on repair uses `change_gripper_width`, which covers only pick_up:
    // the listing must say why that is right, in both renderings.
    let human = stdout(&vlamotor(&["skills"]));
    let line = human
        .lines()
        .skip_while(|l| !l.starts_with("change_gripper_width"))
        .nth(1)
        .unwrap_or_default()
        .to_string();
    assert!(line.contains("covers pick_up (so every task)"), "{line}");
    let words = human.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(words.contains("begins by picking its object up"), "{human}");
    let o = vlamotor(&["skills", "--format", "json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        v["covers_doc"]
            .as_str()
            .is_some_and(|d| d.contains("not-applicable")),
        "{v:#}"
    );
    for skill in v["skills"].as_array().unwrap() {
        let applies: Vec<&str> = skill["applies_to"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|t| t.as_str())
            .collect();
        let covers: Vec<&str> = skill["covers"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|t| t.as_str())
            .collect();
        // What a skill covers it applies to; pick_up (or all) means every task.
        for c in &covers {
            assert!(*c == "all" || applies.contains(c), "{skill:#}");
        }
        if covers.contains(&"pick_up") || covers.contains(&"all") {
            assert_eq!(
                applies,
                ["pick_up", "move_to", "put_on", "put_into"],
                "{skill:#}"
            );
        }
    }
    let cgw = v["skills"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "change_gripper_width")
        .unwrap();
    assert!(
        cgw["applies_to"]
            .as_array()
            .unwrap()
            .contains(&serde_json::json!("put_on"))
    );
}
