//! `vlamotor run`: a program in physics, with the task verdict and feedback.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use miette::{IntoDiagnostic, Result, miette};

use nalgebra::UnitQuaternion;
use vlamotor::check::CheckOptions;
use vlamotor::exec::frames::{Filmer, Moment, check_run_sheet, frame_samples, run_sheet};
use vlamotor::exec::run::{RunOptions, RunReport, run_program};
use vlamotor::export::mcap::{CameraImage, Compression, Recording};
use vlamotor::fsio::write_atomic;
use vlamotor::render::RenderError;
use vlamotor::robot::Robot;
use vlamotor::scene::Scene;

use super::Format;
use super::common::{SkillsArgs, load_checked_program};
use super::output::{Outcome, errln, outln, print_json};
use super::paths::Paths;
use super::render::{CameraArgs, load_state};

/// Arguments of `vlamotor run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The program (`.repair` or `.json`).
    #[arg(value_name = "PROGRAM")]
    pub program: PathBuf,
    /// The scene it runs in.
    #[arg(long, value_name = "SCENE")]
    pub scene: PathBuf,
    /// Start from a saved simulator state (the end of a failed episode) instead of the scene.
    #[arg(long, value_name = "STATE")]
    pub from_state: Option<PathBuf>,
    /// The object the hand holds in the `--from-state` world: the program is checked as
    /// starting with it in the hand, and the run carries it from there.
    #[arg(long, value_name = "OBJ", requires = "from_state")]
    pub holding: Option<String>,
    /// Write the simulator state at the end, to continue from with `--from-state` (`-`:
    /// standard output, and the report goes to stderr).
    #[arg(long, value_name = "FILE")]
    pub save_state: Option<PathBuf>,
    /// Record the run as MCAP for Foxglove (JSON messages: /tf with every link, /scene,
    /// /camera/image, and vlamotor's /joint_states, /gripper, /steps).
    #[arg(long, value_name = "OUT.mcap")]
    pub record: Option<PathBuf>,
    /// Record without camera images (they are rendered at `--frame-rate` otherwise).
    #[arg(long, requires = "record")]
    pub no_images: bool,
    /// Chunk compression of the recording [default: zstd with camera images, none without].
    #[arg(long, value_enum, value_name = "HOW", requires = "record")]
    pub compression: Option<CompressionArg>,
    /// Write the camera frames as PNGs into this folder (`frame_00000.png`…, and
    /// `frames.json` with each frame's time).
    #[arg(long, value_name = "DIR")]
    pub frames: Option<PathBuf>,
    /// Write a contact sheet PNG: the start, every step's end and the final state, captioned.
    #[arg(long, value_name = "PNG")]
    pub sheet: Option<PathBuf>,
    /// Camera frames per second, for `--frames` and the recording (at most 60).
    #[arg(long, value_name = "HZ", default_value_t = 10.0)]
    pub frame_rate: f64,
    #[command(flatten)]
    pub view: CameraArgs,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
    #[command(flatten)]
    pub skills: SkillsArgs,
}

/// `--compression` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CompressionArg {
    /// Uncompressed chunks, for readers without codecs.
    None,
    /// zstd chunks (Foxglove and the MCAP readers decode them).
    Zstd,
}

/// Samples per second kept for recordings: enough for smooth playback in Foxglove.
const RECORD_RATE: f64 = 30.0;

/// Most raw pixel bytes a run may film (the PNGs are kept in memory for the recording).
const MAX_FRAME_BYTES: u64 = 2_000_000_000;

/// Most camera frames per second.
const MAX_FRAME_RATE: f64 = 60.0;

/// Run `vlamotor run`: check (a program that fails `check` does not run), simulate, judge.
pub fn run(args: RunArgs) -> Result<Outcome> {
    // Paths first: a run that cannot save what it made should not run.
    Paths::new()
        .read("PROGRAM", Some(&args.program))
        .read("--scene", Some(&args.scene))
        .read("--from-state", args.from_state.as_deref())
        .read_dirs("--skills", &args.skills.dirs)
        .write("--save-state", args.save_state.as_deref())
        .write("--record", args.record.as_deref())
        .write("--sheet", args.sheet.as_deref())
        .write_dir("--frames", args.frames.as_deref())
        .check()?;
    let (registry, _) = args.skills.load()?;
    let scene = Scene::from_path(&args.scene)?;
    let origin = args.scene.display().to_string();
    let found = super::scene_checks::findings(&scene, &origin, args.format);
    super::scene_checks::refuse_errors(&found, &origin)?;
    if !(args.frame_rate.is_finite() && args.frame_rate > 0.0 && args.frame_rate <= MAX_FRAME_RATE)
    {
        return Err(miette!(
            help = "give a rate in (0, 60], such as 10",
            "--frame-rate {} is not a frame rate",
            args.frame_rate
        ));
    }
    let images = (args.record.is_some() && !args.no_images) || args.frames.is_some();
    // Check the camera before spending time on the run.
    let (filmer, _) = args.view.filmer(&scene, Some(Robot::panda()))?;
    let from_state = args.from_state.as_deref().map(load_state).transpose()?;
    let options = CheckOptions {
        scene: Some(&scene),
        task: None,
        holding: args.holding.as_deref(),
    };
    let program = load_checked_program(&args.program, &registry, &options)?;
    if args.sheet.is_some() {
        check_run_sheet(&filmer, program.steps.len())?;
    }
    let pictures = args.record.is_some() || args.frames.is_some() || args.sheet.is_some();
    if !pictures && args.view.is_set() {
        errln!(
            "warning: camera options only matter with --frames, --sheet or --record; nothing is filmed"
        );
    }
    // Samples at the recording rate at least, so the sheet's step ends are never far off.
    let sample_rate = pictures.then(|| {
        if images {
            RECORD_RATE.max(args.frame_rate)
        } else {
            RECORD_RATE
        }
    });
    let run = run_program(
        &program,
        &scene,
        &registry,
        &RunOptions {
            from_state,
            record_period: sample_rate.map(|r| 1.0 / r),
            holding: args.holding.clone(),
        },
    )?;
    // The end state first, and the report whatever happens to the pictures: the run is not
    // lost to a failed image.
    if let Some(path) = &args.save_state {
        write_atomic(path, run.final_state.to_json_string().as_bytes())?;
    }
    let written = write_pictures(&args, &scene, &filmer, &run, images);
    print_report(&run, &found, args.format)?;
    written?;
    Ok(if run.success {
        Outcome::Ok
    } else {
        Outcome::Findings
    })
}

/// Frames, the recording and the contact sheet the arguments ask for, in that order.
fn write_pictures(
    args: &RunArgs,
    scene: &Scene,
    filmer: &Filmer<'_>,
    run: &RunReport,
    images: bool,
) -> Result<()> {
    let frames = if images {
        let picked = frame_samples(&run.samples, args.frame_rate);
        let (w, h) = filmer.image_size();
        let raw = picked.len() as u64 * u64::from(w) * u64::from(h) * 3;
        if raw > MAX_FRAME_BYTES {
            return Err(miette!(
                help = "lower --frame-rate, --width or --height",
                "{} frames of {w} × {h} would be {:.1} GB of pixels, more than the {} GB a run may film",
                picked.len(),
                raw as f64 / 1e9,
                MAX_FRAME_BYTES / 1_000_000_000
            ));
        }
        picked
            .into_iter()
            .map(|sample| {
                let (frame, camera) = filmer.shot(&Moment::from_sample(sample))?;
                let q = UnitQuaternion::from_rotation_matrix(&camera.rotation).into_inner();
                Ok(CameraImage {
                    time: sample.time,
                    png: frame.rgb.to_png()?,
                    camera_pose: (camera.eye.coords.into(), [q.i, q.j, q.k, q.w]),
                })
            })
            .collect::<Result<Vec<_>, RenderError>>()?
    } else {
        Vec::new()
    };
    if let Some(path) = &args.record {
        let recorded: &[CameraImage] = if args.no_images { &[] } else { &frames };
        // Images are most of a recording's bytes, and zstd takes a third off even PNGs;
        // without them, an uncompressed file suits any reader.
        let compression = match args.compression {
            Some(CompressionArg::None) => Compression::None,
            Some(CompressionArg::Zstd) => Compression::Zstd,
            None if recorded.is_empty() => Compression::None,
            None => Compression::Zstd,
        };
        vlamotor::export::mcap::write(
            path,
            &Recording {
                samples: &run.samples,
                steps: &run.steps,
                scene,
                robot: &Robot::panda(),
                images: recorded,
                camera_frame: "camera",
            },
            compression,
        )?;
    }
    if let Some(dir) = &args.frames {
        write_frames(dir, &frames)?;
    }
    if let Some(path) = &args.sheet {
        write_atomic(path, &run_sheet(filmer, run)?.to_png()?)?;
    }
    Ok(())
}

/// The report on stdout.
fn print_report(
    run: &RunReport,
    found: &[vlamotor::sim::SceneWarning],
    format: Format,
) -> Result<()> {
    match format {
        Format::Json => {
            let mut value = serde_json::to_value(run).map_err(|e| miette!("{e}"))?;
            if let Some(map) = value.as_object_mut() {
                map.insert("scene_warnings".into(), super::scene_checks::to_json(found));
            }
            print_json(&value)?
        }
        Format::Human => {
            for s in &run.steps {
                outln!("{:>3}. {:<28} {:?}", s.step, s.skill, s.status);
            }
            if let Some(c) = &run.checker {
                outln!(
                    "task {} of {}: final {}, any {}",
                    c.kind,
                    c.object,
                    c.success_final,
                    c.success_any
                );
                for p in &c.predicates {
                    outln!(
                        "    {:<22} {}{}",
                        p.name,
                        p.holds,
                        p.value.map(|v| format!(" ({v:.4})")).unwrap_or_default()
                    );
                }
            }
            match &run.feedback {
                None => outln!("success in {:.2} s of simulated time", run.duration_s),
                Some(f) => {
                    outln!(
                        "{} at step {}: {}",
                        f.error_signal.kind.as_str(),
                        f.error_signal.step,
                        f.error_signal.message
                    );
                    outln!(
                        "state: {}",
                        serde_json::to_string(&f.state_deviation).into_diagnostic()?
                    );
                }
            }
        }
    }
    Ok(())
}

/// The frames as PNG files in `dir`, with `frames.json` listing each file and its time.
fn write_frames(dir: &Path, frames: &[CameraImage]) -> Result<()> {
    std::fs::create_dir_all(dir)
        .map_err(|e| miette!("cannot create the frames folder {}: {e}", dir.display()))?;
    let mut index = Vec::with_capacity(frames.len());
    for (k, frame) in frames.iter().enumerate() {
        let name = format!("frame_{k:05}.png");
        write_atomic(&dir.join(&name), &frame.png)?;
        index.push(serde_json::json!({"file": name, "time_s": (frame.time * 1e4).round() / 1e4}));
    }
    let text = serde_json::to_string_pretty(&index).into_diagnostic()?;
    write_atomic(&dir.join("frames.json"), format!("{text}\n").as_bytes())?;
    // Frames of an earlier, longer run into the same folder would read as part of this one.
    let entries = std::fs::read_dir(dir)
        .map_err(|e| miette!("cannot list the frames folder {}: {e}", dir.display()))?;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let stale = name
            .to_str()
            .and_then(|n| n.strip_prefix("frame_")?.strip_suffix(".png"))
            .filter(|k| k.len() == 5 && k.bytes().all(|b| b.is_ascii_digit()))
            .and_then(|k| k.parse::<usize>().ok())
            .is_some_and(|k| k >= frames.len());
        if stale {
            std::fs::remove_file(entry.path()).map_err(|e| {
                miette!(
                    "cannot remove the old frame {}: {e}",
                    entry.path().display()
                )
            })?;
        }
    }
    Ok(())
}
