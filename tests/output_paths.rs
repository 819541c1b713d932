//! What an output path may be, as a user meets it: a FIFO or a device is written through, a
//! symbolic link is followed and survives, `-` is standard output (or refused where a
//! folder is written), `-` is standard input for one reader at most; and every command
//! checks its outputs before it does any work.

mod cli_support;

use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use cli_support::{example, stderr_line as stderr, vlamotor, vlamotor_stdin as with_stdin};

const PNG: &[u8] = b"\x89PNG\r\n\x1a\n";

fn temp_dir(name: &str) -> PathBuf {
    cli_support::temp_dir("output-paths", name)
}

fn scene() -> String {
    example("put_on/coke_can_on_plate.scene.json")
}

fn program() -> String {
    example("put_on/slipped_can.repair")
}

/// `render` of the example scene, small, to `out`.
fn render_to(out: &str) -> Output {
    vlamotor(&[
        "render",
        "--scene",
        &scene(),
        "--width",
        "64",
        "--height",
        "48",
        "-o",
        out,
    ])
}

fn mkfifo(path: &Path) {
    let status = Command::new("mkfifo").arg(path).status().unwrap();
    assert!(status.success());
}

/// The bytes `render` writes to a plain file: what every other kind of path must get.
fn reference_png(dir: &Path) -> Vec<u8> {
    let file = dir.join("reference.png");
    let out = render_to(file.to_str().unwrap());
    assert!(out.status.success(), "{}", stderr(&out));
    let bytes = std::fs::read(&file).unwrap();
    assert!(bytes.starts_with(PNG));
    bytes
}

/// Run `vlamotor args` while a thread reads `fifo`; the bytes it read. A command that
/// fails before opening the FIFO would leave the reader waiting: the test opens it then.
fn read_fifo_while(fifo: &Path, args: &[&str]) -> (Output, Vec<u8>) {
    let reader = {
        let fifo = fifo.to_path_buf();
        std::thread::spawn(move || std::fs::read(fifo).unwrap())
    };
    let out = vlamotor(args);
    if out.status.code() == Some(2) {
        drop(std::fs::OpenOptions::new().write(true).open(fifo));
    }
    (out, reader.join().unwrap())
}

#[test]
fn a_fifo_gets_the_whole_output_and_stays_a_fifo() {
    let dir = temp_dir("fifo");
    let expected = reference_png(&dir);
    let fifo = dir.join("pipe");
    mkfifo(&fifo);
    let fifo_arg = fifo.display().to_string();
    let scene = scene();
    let render = [
        "render", "--scene", &scene, "--width", "64", "--height", "48", "-o", &fifo_arg,
    ];
    let (out, bytes) = read_fifo_while(&fifo, &render);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(bytes, expected);
    assert!(fifo.symlink_metadata().unwrap().file_type().is_fifo());
    // A recording is made piece by piece, seeking: it reaches a FIFO whole too.
    let program = program();
    let run = [
        "run",
        &program,
        "--scene",
        &scene,
        "--record",
        &fifo_arg,
        "--no-images",
    ];
    let (out, bytes) = read_fifo_while(&fifo, &run);
    assert_ne!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(bytes.starts_with(b"\x89MCAP0\r\n") && bytes.ends_with(b"\x89MCAP0\r\n"));
    assert!(fifo.symlink_metadata().unwrap().file_type().is_fifo());
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        2,
        "no file beside the FIFO"
    );
}

#[test]
fn a_symlink_is_followed_and_kept() {
    let dir = temp_dir("symlink");
    let expected = reference_png(&dir);
    let target = dir.join("real.png");
    std::fs::write(&target, b"old").unwrap();
    let link = dir.join("link.png");
    std::os::unix::fs::symlink("real.png", &link).unwrap();
    let out = render_to(link.to_str().unwrap());
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(link.symlink_metadata().unwrap().file_type().is_symlink());
    assert_eq!(std::fs::read_link(&link).unwrap(), Path::new("real.png"));
    assert_eq!(std::fs::read(&target).unwrap(), expected);
    // A link to a folder is no output file.
    let to_dir = dir.join("to_dir");
    std::os::unix::fs::symlink(&dir, &to_dir).unwrap();
    let out = render_to(to_dir.to_str().unwrap());
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("is a folder"), "{}", stderr(&out));
}

#[test]
fn dash_is_standard_output_and_the_summary_moves_to_stderr() {
    let dir = temp_dir("stdout");
    let expected = reference_png(&dir);
    let out = render_to("-");
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(out.stdout, expected);
    // The JSON summary would mix with the PNG: it goes to stderr instead.
    let out = vlamotor(&[
        "render",
        "--scene",
        &scene(),
        "--width",
        "64",
        "--height",
        "48",
        "-o",
        "-",
        "--format",
        "json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(out.stdout, expected);
    let summary: serde_json::Value = serde_json::from_slice(&out.stderr).unwrap();
    assert_eq!(summary["files"][0], "-");
    // Two outputs cannot share it.
    let out = vlamotor(&["render", "--scene", &scene(), "-o", "-", "--depth", "-"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("--output and --depth are both `-`"),
        "{}",
        stderr(&out)
    );
    assert!(out.stdout.is_empty());
}

#[test]
fn dash_for_a_folder_output_is_refused_naming_the_flag() {
    let dir = temp_dir("dash-dir");
    let pool = dir.join("pool");
    let weights = dir.join("w.json").display().to_string();
    let cases: &[(&str, &[&str])] = &[
        (
            "--output",
            &[
                "generate", "--task", "put_on", "--count", "1", "--seed", "1", "-o", "-",
            ],
        ),
        (
            "--output",
            &["test", "POOL", "--policy", "expert", "-o", "-"],
        ),
        ("--output", &["demos", "POOL", "-o", "-"]),
        ("--output", &["repair", "RUNS", "-o", "-"]),
        (
            "--output",
            &["export", "RUNS", "--format", "jsonl", "-o", "-"],
        ),
        (
            "--frames",
            &["run", "PROGRAM", "--scene", "SCENE", "--frames", "-"],
        ),
        (
            "--dataset",
            &["train-policy", "POOL", "-o", "WEIGHTS", "--dataset", "-"],
        ),
        ("--output", &["train-policy", "POOL", "-o", "-"]),
    ];
    for (flag, args) in cases {
        let pool_arg = pool.display().to_string();
        let args: Vec<&str> = args
            .iter()
            .map(|a| match *a {
                "POOL" | "RUNS" => pool_arg.as_str(),
                "WEIGHTS" => weights.as_str(),
                other => other,
            })
            .collect();
        let out = vlamotor(&args);
        let text = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {text}");
        assert!(
            text.contains(&format!("{flag} cannot be `-`")),
            "{args:?}: {text}"
        );
    }
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        0,
        "nothing was made"
    );
}

/// A character device node of our own in `dir` (major, minor), or `None` where `mknod` is
/// not permitted. Never the machine's own `/dev/null` or `/dev/full`: as root, a regression
/// that renamed over one would replace the device every other program uses.
fn device(dir: &Path, name: &str, major: &str, minor: &str) -> Option<std::path::PathBuf> {
    let path = dir.join(name);
    Command::new("mknod")
        .arg(&path)
        .args(["c", major, minor])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
        .then_some(path)
}

#[test]
fn dev_null_and_a_device_node_are_written_through() {
    // `/dev/stdout` on a pipe is a chain of the kernel's links ending in `pipe:[…]`.
    let out = render_to("/dev/stdout");
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(out.stdout.starts_with(PNG));
    let dir = temp_dir("device");
    let Some(null) = device(&dir, "null", "1", "3") else {
        eprintln!("mknod not permitted here: device nodes were not tested");
        return;
    };
    let out = render_to(null.to_str().unwrap());
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        null.symlink_metadata()
            .unwrap()
            .file_type()
            .is_char_device()
    );
    // A full device: the error is reported and the node stays.
    let full = device(&dir, "full", "1", "7").expect("mknod worked a moment ago");
    let out = render_to(full.to_str().unwrap());
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("No space left on device"),
        "{}",
        stderr(&out)
    );
    assert!(
        full.symlink_metadata()
            .unwrap()
            .file_type()
            .is_char_device()
    );
}

#[test]
fn dash_reads_standard_input_once() {
    let text = std::fs::read(scene()).unwrap();
    let out = with_stdin(
        &[
            "render", "--scene", "-", "--width", "32", "--height", "24", "-o", "-",
        ],
        &text,
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(out.stdout.starts_with(PNG));
    let out = with_stdin(&["ground", "-", "--scene", "-"], &text);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("PROGRAM and --scene are both `-`"),
        "{}",
        stderr(&out)
    );
    let out = with_stdin(&["abstract", "-"], b"{}");
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("RECORD cannot be `-`"),
        "{}",
        stderr(&out)
    );
}

/// One row per output flag: the command, with every output in a folder that does not
/// exist (`NODIR`). Inputs are real where the command would otherwise do work first, so a
/// missing check shows as a run, a file, or an input error instead of the output's.
struct Row {
    flag: &'static str,
    args: &'static [&'static str],
}

const ROWS: &[Row] = &[
    Row {
        flag: "--record",
        args: &[
            "run",
            "PROGRAM",
            "--scene",
            "SCENE",
            "--record",
            "NODIR/x.mcap",
        ],
    },
    Row {
        flag: "--save-state",
        args: &[
            "run",
            "PROGRAM",
            "--scene",
            "SCENE",
            "--save-state",
            "NODIR/s.json",
        ],
    },
    Row {
        flag: "--sheet",
        args: &[
            "run",
            "PROGRAM",
            "--scene",
            "SCENE",
            "--sheet",
            "NODIR/s.png",
        ],
    },
    Row {
        flag: "--frames",
        args: &[
            "run",
            "PROGRAM",
            "--scene",
            "SCENE",
            "--frames",
            "NODIR/frames",
        ],
    },
    Row {
        flag: "--output",
        args: &["render", "--scene", "SCENE", "-o", "NODIR/a.png"],
    },
    Row {
        flag: "--depth",
        args: &[
            "render",
            "--scene",
            "SCENE",
            "-o",
            "OUT/a.png",
            "--depth",
            "NODIR/d.png",
        ],
    },
    Row {
        flag: "--seg",
        args: &[
            "render",
            "--scene",
            "SCENE",
            "-o",
            "OUT/a.png",
            "--seg",
            "NODIR/s.png",
        ],
    },
    Row {
        flag: "--seg-ids",
        args: &[
            "render",
            "--scene",
            "SCENE",
            "-o",
            "OUT/a.png",
            "--seg-ids",
            "NODIR/s.json",
        ],
    },
    Row {
        flag: "--output",
        args: &[
            "generate",
            "--task",
            "put_on",
            "--count",
            "2",
            "--seed",
            "1",
            "-o",
            "NODIR/pool",
        ],
    },
    Row {
        flag: "--output",
        args: &["test", "POOL", "--policy", "expert", "-o", "NODIR/runs"],
    },
    Row {
        flag: "--output",
        args: &["demos", "POOL", "-o", "NODIR/demos"],
    },
    Row {
        flag: "--output",
        args: &[
            "train-policy",
            "POOL",
            "--epochs",
            "1",
            "-o",
            "NODIR/w.json",
        ],
    },
    Row {
        flag: "--dataset",
        args: &[
            "train-policy",
            "POOL",
            "--epochs",
            "1",
            "-o",
            "OUT/w.json",
            "--dataset",
            "NODIR/ds",
        ],
    },
    Row {
        flag: "--output",
        args: &["repair", "POOL", "-o", "NODIR/repairs"],
    },
    Row {
        flag: "--output",
        args: &["export", "POOL", "--format", "jsonl", "-o", "NODIR/ds"],
    },
    Row {
        flag: "--output",
        args: &[
            "select",
            "POOL",
            "--train",
            "POOL",
            "--budget",
            "1",
            "-o",
            "NODIR/s.json",
        ],
    },
    Row {
        flag: "--write-problems",
        args: &[
            "bench",
            "ik",
            "--n",
            "5",
            "--write-problems",
            "NODIR/p.json",
        ],
    },
    Row {
        flag: "--write-problems",
        args: &[
            "bench",
            "plan",
            "--n",
            "5",
            "--write-problems",
            "NODIR/p.json",
        ],
    },
];

#[test]
fn every_command_checks_its_outputs_before_any_work() {
    let dir = temp_dir("fail-fast");
    // A real pool, so commands that read one would start working without the check.
    let pool = dir.join("pool");
    cli_support::generate_pool(&pool, "put_on", 2, 1, "wide");
    let out_dir = dir.join("out");
    std::fs::create_dir(&out_dir).unwrap();
    let listing = |d: &Path| {
        let mut names: Vec<_> = walk(d);
        names.sort();
        names
    };
    let before = listing(&dir);
    for row in ROWS {
        let nodir = dir.join("nodir");
        let (program, scene) = (program(), scene());
        let args: Vec<String> = row
            .args
            .iter()
            .map(|a| {
                a.replace("NODIR", nodir.to_str().unwrap())
                    .replace("OUT", out_dir.to_str().unwrap())
                    .replace("PROGRAM", &program)
                    .replace("SCENE", &scene)
                    .replace("POOL", pool.to_str().unwrap())
            })
            .collect();
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = vlamotor(&args);
        let text = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {text}");
        assert!(
            text.contains(row.flag) && text.contains("nodir") && text.contains("does not exist"),
            "{args:?} must name the flag and the missing folder: {text}"
        );
        // No work: nothing printed (a run prints its steps), nothing written anywhere.
        assert!(
            out.stdout.is_empty(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stdout)
        );
        assert!(!text.contains("Ok"), "{args:?}: {text}");
        assert_eq!(listing(&dir), before, "{args:?} wrote something");
    }
}

/// Every path under `dir`, relative to it.
fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap().flatten() {
            let path = entry.path();
            found.push(path.strip_prefix(dir).unwrap().to_path_buf());
            if entry.file_type().unwrap().is_dir() {
                stack.push(path);
            }
        }
    }
    found
}
