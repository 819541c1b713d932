//! `vlamotor generate` run as a user runs it: real directories, the index, reruns, exit codes,
//! and the generated scenes loaded and rendered by the rest of the tool.

mod cli_support;

use std::path::{Path, PathBuf};
use std::process::Output;

use cli_support::{stderr, vlamotor};

use vlamotor::campaign::{GENERATOR_VERSION, PoolIndex, Profile, generate_case};
use vlamotor::render::{PinholeCamera, RenderOptions, SEG_FIRST_OBJECT, World};
use vlamotor::scene::Scene;
use vlamotor::task::TaskKind;

fn temp_dir(name: &str) -> PathBuf {
    cli_support::temp_dir("generate", name)
}

/// Whether the error text says `phrase`, however miette wrapped its lines.
fn says(o: &Output, phrase: &str) -> bool {
    let flat = |s: &str| -> String {
        s.chars()
            .filter(|c| !c.is_whitespace() && *c != '|')
            .collect()
    };
    flat(&stderr(o)).contains(&flat(phrase))
}

fn json_ok(args: &[&str]) -> serde_json::Value {
    let out = vlamotor(args);
    assert!(out.status.success(), "{}", stderr(&out));
    serde_json::from_slice(&out.stdout).expect("json summary")
}

fn read_index(dir: &Path) -> PoolIndex {
    serde_json::from_str(&std::fs::read_to_string(dir.join("index.json")).unwrap()).unwrap()
}

/// Every file of `dir`, name and bytes, sorted.
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}

#[test]
fn generates_loadable_scenes_and_an_index_and_reruns_idempotently() {
    let dir = temp_dir("all");
    let d = dir.to_str().unwrap();
    let args = [
        "generate", "--task", "all", "--count", "3", "--seed", "42", "-o", d, "--format", "json",
    ];
    let summary = json_ok(&args);
    assert_eq!(summary["cases"], 12);
    assert_eq!(summary["written"], 12);
    assert_eq!(summary["generator_version"], GENERATOR_VERSION);

    let index = read_index(&dir);
    assert_eq!(index.params.seed, 42);
    assert_eq!(index.params.profile, Profile::Wide);
    assert_eq!(index.params.count, 3);
    assert_eq!(index.params.tasks, TaskKind::ALL.to_vec());
    assert_eq!(index.cases.len(), 12);
    for entry in &index.cases {
        assert_eq!(entry.file, format!("{}.scene.json", entry.id));
        assert_eq!(entry.id, format!("{}_{:05}", entry.task, entry.index));
        let scene = Scene::from_path(&dir.join(&entry.file)).expect("the scene loads");
        let task = scene.task.as_ref().expect("a task");
        assert_eq!(task.kind, entry.task);
        assert_eq!(task.object, entry.object);
        assert_eq!(task.target, entry.target);
        assert_eq!(task.instruction, entry.instruction);
        assert_eq!(scene.objects.len(), entry.object_count);
        assert_eq!(scene.lighting.intensity, entry.lighting);
        assert!(vlamotor::sim::scene_warnings(&scene).is_empty());
        // The library and the file agree: case k is a function of (seed, task, k).
        let case = generate_case(entry.task, entry.index, 42, Profile::Wide).unwrap();
        assert_eq!(case.scene, scene);
        assert_eq!(case.perturbation.camera, entry.camera_jitter);
    }
    let before = snapshot(&dir);
    assert_eq!(before.len(), 13);

    // Same parameters: nothing rewritten, same bytes.
    let again = json_ok(&args);
    assert_eq!(again["written"], 0);
    assert_eq!(again["unchanged"], 12);
    assert_eq!(snapshot(&dir), before);

    // An interrupted run resumes: a lost case and a lost index come back identical.
    std::fs::remove_file(dir.join("put_on_00001.scene.json")).unwrap();
    std::fs::remove_file(dir.join("index.json")).unwrap();
    let resumed = json_ok(&args);
    assert_eq!(resumed["written"], 1);
    assert_eq!(snapshot(&dir), before);

    // Another directory, same parameters: byte-identical files.
    let twin = temp_dir("twin");
    let t = twin.to_str().unwrap();
    let mut twin_args = args;
    twin_args[8] = t;
    json_ok(&twin_args);
    assert_eq!(snapshot(&twin), before);

    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::remove_dir_all(&twin).unwrap();
}

#[test]
fn other_parameters_need_force_and_replace_the_pool() {
    let dir = temp_dir("force");
    let d = dir.to_str().unwrap();
    json_ok(&[
        "generate", "--task", "pick_up", "--count", "4", "--seed", "1", "-o", d, "--format", "json",
    ]);
    let other = [
        "generate",
        "--task",
        "pick_up",
        "--count",
        "2",
        "--seed",
        "2",
        "--profile",
        "narrow",
        "-o",
        d,
    ];
    let refused = vlamotor(&other);
    assert_eq!(refused.status.code(), Some(2), "{}", stderr(&refused));
    assert!(says(&refused, "other parameters"), "{}", stderr(&refused));
    assert_eq!(read_index(&dir).params.seed, 1, "the old pool is untouched");

    let mut forced = other.to_vec();
    forced.extend(["--force", "--format", "json"]);
    let summary = json_ok(&forced);
    assert_eq!(summary["removed"], 2);
    let index = read_index(&dir);
    assert_eq!(index.params.profile, Profile::Narrow);
    assert_eq!(index.cases.len(), 2);
    // Only the new pool's files remain.
    assert_eq!(snapshot(&dir).len(), 3);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_arguments_exit_2() {
    let dir = temp_dir("bad");
    let d = dir.to_str().unwrap();
    for args in [
        vec![
            "generate", "--task", "juggle", "--count", "1", "--seed", "1", "-o", d,
        ],
        vec![
            "generate", "--task", "pick_up", "--count", "0", "--seed", "1", "-o", d,
        ],
        vec![
            "generate", "--task", "pick_up", "--count", "100001", "--seed", "1", "-o", d,
        ],
        vec![
            "generate", "--task", "pick_up", "--count", "-3", "--seed", "1", "-o", d,
        ],
        vec![
            "generate", "--task", "pick_up", "--count", "1", "--seed", "x", "-o", d,
        ],
        vec![
            "generate", "--task", "pick_up", "--count", "1", "--seed", "1",
        ],
        vec![
            "generate",
            "--task",
            "pick_up",
            "--count",
            "1",
            "--seed",
            "1",
            "--profile",
            "tiny",
            "-o",
            d,
        ],
    ] {
        let out = vlamotor(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
    }
    let out = vlamotor(&[
        "generate", "--task", "pick_up", "--count", "100001", "--seed", "1", "-o", d,
    ]);
    assert!(says(&out, "1 to 100000"), "{}", stderr(&out));
    // A file where the directory should be.
    let file = dir.join("plain");
    std::fs::write(&file, "x").unwrap();
    let out = vlamotor(&[
        "generate",
        "--task",
        "pick_up",
        "--count",
        "1",
        "--seed",
        "1",
        "-o",
        file.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    // A broken index is reported, not overwritten.
    std::fs::write(dir.join("index.json"), "{not json").unwrap();
    let out = vlamotor(&[
        "generate", "--task", "pick_up", "--count", "1", "--seed", "1", "-o", d,
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(says(&out, "not a vlamotor pool index"), "{}", stderr(&out));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_generated_scene_of_each_task_renders() {
    for (k, task) in TaskKind::ALL.into_iter().enumerate() {
        for profile in [Profile::Wide, Profile::Narrow] {
            let case = generate_case(task, k, 9, profile).unwrap();
            let scene = &case.scene;
            let camera = PinholeCamera::from_scene(scene.camera.as_ref().unwrap())
                .unwrap()
                .with_size(48, 48)
                .unwrap();
            let world = World::new(scene, None).unwrap();
            let frame = world.render(&camera, &RenderOptions::default()).unwrap();
            // The task's objects are in view of the (jittered) camera.
            let seen = |i: usize| frame.seg.data.contains(&(SEG_FIRST_OBJECT + i as u16));
            assert!(seen(0), "{}: object A not in view", case.id);
            if task.has_target() {
                assert!(seen(1), "{}: target B not in view", case.id);
            }
        }
    }
    // And through the command line, from the file.
    let dir = temp_dir("render");
    let d = dir.to_str().unwrap();
    json_ok(&[
        "generate", "--task", "put_into", "--count", "1", "--seed", "3", "-o", d, "--format",
        "json",
    ]);
    let png = dir.join("rgb.png");
    let out = vlamotor(&[
        "render",
        "--scene",
        dir.join("put_into_00000.scene.json").to_str().unwrap(),
        "--width",
        "32",
        "--height",
        "32",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(std::fs::metadata(&png).unwrap().len() > 0);
    std::fs::remove_dir_all(&dir).unwrap();
}
