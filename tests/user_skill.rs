//! A user skill, as the README's "Write a new skill" shows it: the declaration in
//! `examples/user_skill/skills/` is listed, checks, grounds and succeeds in physics through
//! `--skills DIR`, and a broken copy of it is reported as `invalid-declaration`.

mod cli_support;

use std::path::{Path, PathBuf};

use cli_support::{json, stderr, vlamotor};

const SKILLS: &str = "examples/user_skill/skills";
const PROGRAM: &str = "examples/user_skill/programs/can_on_plate.repair";
const SCENE: &str = "examples/put_on/coke_can_on_plate.scene.json";

fn temp_dir(name: &str) -> PathBuf {
    cli_support::temp_dir("user-skill", name)
}

#[test]
fn the_user_skill_is_listed_with_its_signature() {
    let o = vlamotor(&["skills", "--skills", SKILLS, "--format", "json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json(&o);
    let skills = v["skills"].as_array().unwrap();
    assert_eq!(skills.len(), 17, "16 built-ins and the user skill");
    let skill = skills
        .iter()
        .find(|s| s["name"] == "place_and_release")
        .expect("place_and_release is listed");
    assert_eq!(skill["category"], "interaction");
    let params: Vec<&str> = skill["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(params, ["target", "dx", "dy", "settle", "retreat"]);
    assert_eq!(skill["requires"][0], "holding(any)");
    assert_eq!(skill["ensures"][0], "hand_empty");
    assert!(
        skill["origin"]
            .as_str()
            .is_some_and(|o| o.ends_with("place_and_release.skill")),
        "{skill}"
    );
}

#[test]
fn the_program_needs_the_skill_directory_to_check() {
    let o = vlamotor(&["check", PROGRAM, "--scene", SCENE, "--skills", SKILLS]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = vlamotor(&["check", PROGRAM, "--scene", SCENE, "--format", "json"]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(json(&o)["diagnostics"][0]["code"], "unknown-skill");
}

#[test]
fn the_user_skill_grounds_into_its_body() {
    let o = vlamotor(&["ground", PROGRAM, "--scene", SCENE, "--skills", SKILLS]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json(&o);
    assert!(v["error"].is_null(), "{}", v["error"]);
    let step = &v["steps"][3];
    assert_eq!(step["skill"], "place_and_release");
    assert_eq!(step["status"], "ok");
    let ops: Vec<(&str, &str)> = step["ops"]
        .as_array()
        .unwrap()
        .iter()
        .map(|op| (op["op"].as_str().unwrap(), op["from"].as_str().unwrap()))
        .collect();
    assert_eq!(
        ops,
        [
            ("set_place_offset", "place_with_offset"),
            ("move_to", "place_with_offset"),
            ("move_linear", "place_with_offset"),
            ("wait", "place_and_release"),
            ("open_gripper", "release_object"),
            ("move_linear", "release_object"),
        ],
        "the body's skills expand into their own operations"
    );
}

#[test]
fn the_user_skill_succeeds_in_physics() {
    let o = vlamotor(&[
        "run", PROGRAM, "--scene", SCENE, "--skills", SKILLS, "--format", "json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["success"], true, "{}", v["feedback"]);
    assert!(v["feedback"].is_null());
    let steps = v["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 5);
    assert!(steps.iter().all(|s| s["status"] == "ok"), "{steps:?}");
    let checker = &v["checker"];
    assert_eq!(checker["kind"], "put_on");
    assert_eq!(checker["success_final"], true);
    assert!(
        checker["predicates"]
            .as_array()
            .unwrap()
            .iter()
            .all(|p| p["holds"] == true),
        "{checker}"
    );
}

#[test]
fn a_broken_declaration_is_an_invalid_declaration() {
    let good = std::fs::read_to_string(Path::new(SKILLS).join("place_and_release.skill")).unwrap();
    for (name, from, to, message) in [
        (
            "typo",
            "wait(settle)",
            "wait(setle)",
            "`setle` is not a parameter of `place_and_release`",
        ),
        (
            "ensures-any",
            "ensures hand_empty",
            "ensures holding(any)",
            "`any` can only be required, not ensured",
        ),
    ] {
        let dir = temp_dir(name);
        let broken = good.replace(from, to);
        assert_ne!(broken, good, "{name}");
        std::fs::write(dir.join("place_and_release.skill"), broken).unwrap();
        let d = dir.to_str().unwrap();
        let o = vlamotor(&["check", PROGRAM, "--scene", SCENE, "--skills", d]);
        assert_eq!(o.status.code(), Some(1), "{name}");
        let err = stderr(&o);
        assert!(
            err.contains("invalid-declaration")
                && err.contains("place_and_release.skill")
                && err.contains(message),
            "{name}: {err}"
        );
        // The skill did not load, so the program that calls it does not check, and does not run.
        assert!(err.contains("unknown-skill"), "{name}: {err}");
        let o = vlamotor(&["run", PROGRAM, "--scene", SCENE, "--skills", d]);
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        std::fs::remove_dir_all(&dir).unwrap();
    }
    // The help names the parameter that was meant.
    let dir = temp_dir("help");
    std::fs::write(
        dir.join("place_and_release.skill"),
        good.replace("wait(settle)", "wait(setle)"),
    )
    .unwrap();
    let o = vlamotor(&["skills", "--skills", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("did you mean `settle`?"),
        "{}",
        stderr(&o)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
