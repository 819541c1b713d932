//! `vlamotor render` (images of a scene) and `vlamotor bench render` (frame times).

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, ValueEnum};
use miette::{IntoDiagnostic, Result, miette};
use serde_json::json;

use vlamotor::exec::frames::{Filmer, Moment, Viewpoint};
use vlamotor::fsio::{read_text, write_atomic};
use vlamotor::render::{
    CameraView, Perturbation, PerturbationRanges, PinholeCamera, RenderOptions, RobotGeometry,
    World, WristMount,
};
use vlamotor::robot::Robot;
use vlamotor::scene::Scene;
use vlamotor::sim::SimState;

/// The gripper opening drawn at a scene's start: scenes start with the gripper fully open (8 cm).
pub const START_GRIPPER_WIDTH: f64 = 0.08;

use super::Format;
use super::output::{Outcome, errln, outln, print_json};
use super::paths::Paths;

/// Which viewpoint to render from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Default)]
pub enum ViewArg {
    /// The scene's camera, or `front` when the scene has none.
    #[default]
    Scene,
    /// Across the table, facing the robot.
    Front,
    /// Straight down onto the table.
    Top,
    /// From the robot's right.
    Side,
    /// On the hand, looking along the fingers (moves with the arm).
    Wrist,
}

/// The camera options shared by `render` and `run`.
#[derive(Debug, Args)]
pub struct CameraArgs {
    /// Viewpoint.
    #[arg(long, value_enum, default_value_t)]
    pub camera: ViewArg,
    /// Image width in pixels (default: the scene camera's, or 224).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels (default: the scene camera's, or 224).
    #[arg(long)]
    pub height: Option<u32>,
    /// Apply a VLATest perturbation (lighting ×[1/20, 20], camera ±5 cm, ±5°) drawn from
    /// this seed (a wrist camera gets the lighting only: it is fixed to the hand).
    #[arg(long = "perturb-seed", value_name = "N")]
    pub perturb_seed: Option<u64>,
    /// Skip shadow rays.
    #[arg(long)]
    pub no_shadows: bool,
}

impl CameraArgs {
    /// Whether any option differs from its default.
    pub fn is_set(&self) -> bool {
        self.camera != ViewArg::default()
            || self.width.is_some()
            || self.height.is_some()
            || self.perturb_seed.is_some()
            || self.no_shadows
    }

    /// The filmer of `scene` these options describe, with the perturbation drawn.
    pub fn filmer<'a>(
        &self,
        scene: &'a Scene,
        robot: Option<Robot>,
    ) -> Result<(Filmer<'a>, Perturbation)> {
        let mut perturbation = self.perturb_seed.map_or_else(Perturbation::default, |s| {
            Perturbation::sample(s, &PerturbationRanges::VLATEST)
        });
        if self.camera == ViewArg::Wrist {
            // Fixed to the hand: only the lighting changes (and is reported).
            perturbation.camera = Default::default();
        }
        let scene_size = scene
            .camera
            .as_ref()
            .filter(|_| self.camera == ViewArg::Scene)
            .map_or((224, 224), |c| (c.width, c.height));
        let (w, h) = (
            self.width.unwrap_or(scene_size.0),
            self.height.unwrap_or(scene_size.1),
        );
        let fixed = |view| -> Result<Viewpoint> {
            let camera = PinholeCamera::view(view, scene, w, h)?;
            Ok(Viewpoint::Fixed(camera.perturbed(&perturbation.camera)?))
        };
        let viewpoint = match self.camera {
            ViewArg::Scene => fixed(CameraView::Scene)?,
            ViewArg::Front => fixed(CameraView::Front)?,
            ViewArg::Top => fixed(CameraView::Top)?,
            ViewArg::Side => fixed(CameraView::Side)?,
            ViewArg::Wrist => {
                let mount = WristMount::panda_default(w, h);
                mount.validate()?;
                Viewpoint::Wrist(mount)
            }
        };
        let options = self.options(&perturbation);
        Ok((Filmer::new(scene, robot, viewpoint, options), perturbation))
    }

    fn options(&self, perturbation: &Perturbation) -> RenderOptions {
        RenderOptions {
            lighting_scale: perturbation.lighting_scale,
            shadows: !self.no_shadows,
            threads: 0,
        }
    }
}

/// Arguments of `vlamotor render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The scene to render.
    #[arg(long, value_name = "SCENE")]
    pub scene: PathBuf,
    /// Draw the world as a saved simulator state has it (`vlamotor run --save-state`)
    /// instead of the scene's start.
    #[arg(long, value_name = "STATE")]
    pub state: Option<PathBuf>,
    #[command(flatten)]
    pub view: CameraArgs,
    /// Where to write the RGB PNG (`-`: standard output).
    #[arg(short = 'o', long = "output", value_name = "PNG")]
    pub output: PathBuf,
    /// Also write the depth as a 16-bit grey PNG in millimetres (0 = background).
    #[arg(long, value_name = "PNG")]
    pub depth: Option<PathBuf>,
    /// Also write the instance segmentation as an indexed PNG (index = instance id).
    #[arg(long, value_name = "PNG")]
    pub seg: Option<PathBuf>,
    /// Write the segmentation ids, their colours and the objects they stand for as JSON.
    #[arg(long = "seg-ids", value_name = "JSON")]
    pub seg_ids: Option<PathBuf>,
    /// Leave the robot out (it is drawn at the scene's start joints, or the state's, otherwise).
    #[arg(long)]
    pub no_robot: bool,
    /// Output format of the summary on stdout (`human` prints nothing on success).
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// Run `vlamotor render`.
pub fn run(args: RenderArgs) -> Result<Outcome> {
    Paths::new()
        .read("--scene", Some(&args.scene))
        .read("--state", args.state.as_deref())
        .write("--output", Some(&args.output))
        .write("--depth", args.depth.as_deref())
        .write("--seg", args.seg.as_deref())
        .write("--seg-ids", args.seg_ids.as_deref())
        .check()?;
    let scene = Scene::from_path(&args.scene)?;
    // A picture of an implausible scene still shows what is wrong with it: findings only.
    let found =
        super::scene_checks::findings(&scene, &args.scene.display().to_string(), args.format);
    let moment = match &args.state {
        Some(path) => {
            let state = load_state(path)?;
            if let Some(stray) = state.objects.iter().find(|o| scene.object(&o.id).is_none()) {
                return Err(miette!(
                    help = "render a state with the scene it was saved from",
                    "{}: the state has an object `{}` that {} does not",
                    path.display(),
                    stray.id,
                    args.scene.display()
                ));
            }
            Moment::from_state(&state)
        }
        None => Moment {
            time: 0.0,
            joints: scene.robot.start_joints().to_vec(),
            gripper: START_GRIPPER_WIDTH,
            objects: Vec::new(),
        },
    };
    let robot = if args.no_robot {
        None
    } else {
        Some(scene_robot(&scene)?)
    };
    let (filmer, perturbation) = args.view.filmer(&scene, robot)?;
    let world = filmer.world(&moment)?;
    let camera = filmer.camera(&moment)?;
    let frame = world.render(&camera, filmer.options())?;
    for w in &frame.warnings {
        errln!("{:?}", miette::Report::new(w.clone()));
    }
    write(&args.output, &frame.rgb.to_png()?)?;
    let mut files = vec![args.output.display().to_string()];
    if let Some(path) = &args.depth {
        write(path, &frame.depth.to_png_mm()?)?;
        files.push(path.display().to_string());
    }
    if let Some(path) = &args.seg {
        write(path, &frame.seg.to_png(&world.instances().palette())?)?;
        files.push(path.display().to_string());
    }
    if let Some(path) = &args.seg_ids {
        let text = serde_json::to_string_pretty(world.instances()).into_diagnostic()?;
        write(path, format!("{text}\n").as_bytes())?;
        files.push(path.display().to_string());
    }
    if args.format == Format::Json {
        print_json(&json!({
            "files": files,
            "width": camera.width,
            "height": camera.height,
            "camera": {
                "position": camera.eye.coords.as_slice(),
                "forward": (camera.rotation * nalgebra::Vector3::z()).as_slice(),
                "fov_deg": camera.fov_y_deg,
            },
            "time_s": moment.time,
            "perturbation": args.view.perturb_seed.map(|_| perturbation),
            "warnings": frame.warnings.iter().map(|w| w.to_string()).collect::<Vec<_>>(),
            "scene_warnings": super::scene_checks::to_json(&found),
        }))?;
    }
    Ok(Outcome::Ok)
}

/// A simulator state saved by `vlamotor run --save-state`.
pub fn load_state(path: &Path) -> Result<SimState> {
    let text = read_text(path, 16 << 20)?;
    SimState::from_json_str(&text).map_err(|e| {
        miette::miette!(
            help = "save one with `vlamotor run ... --save-state FILE`",
            "{}: not a simulator state: {e}",
            path.display()
        )
    })
}

/// The scene's robot: its URDF (relative to the scene file), or the embedded Panda.
fn scene_robot(scene: &Scene) -> Result<Robot> {
    Robot::for_scene(scene).map_err(|e| {
        miette::miette!(
            help = "the scene's robot.urdf is read relative to the scene file; pass --no-robot to render without it",
            "{e}"
        )
    })
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, bytes)?;
    Ok(())
}

/// Arguments of `vlamotor bench render`.
#[derive(Debug, Args)]
pub struct BenchRenderArgs {
    /// Scene to render (default: the put-on example).
    #[arg(long, value_name = "SCENE")]
    pub scene: Option<PathBuf>,
    /// Image width.
    #[arg(long, default_value_t = 224)]
    pub width: u32,
    /// Image height.
    #[arg(long, default_value_t = 224)]
    pub height: u32,
    /// Frames to time.
    #[arg(long, default_value_t = 200)]
    pub iterations: u32,
    /// Worker threads (0: the machine's parallelism).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Leave out the arm (the Panda at its ready pose: 12 capsules, 2 finger boxes).
    #[arg(long)]
    pub no_robot: bool,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// Run `vlamotor bench render`: time RGB + depth + segmentation frames from the front view.
pub fn bench(args: BenchRenderArgs) -> Result<Outcome> {
    let scene = match &args.scene {
        Some(p) => Scene::from_path(p)?,
        None => serde_json::from_str(include_str!(
            "../../examples/put_on/coke_can_on_plate.scene.json"
        ))
        .into_diagnostic()?,
    };
    let robot = if args.no_robot {
        None
    } else {
        Some(RobotGeometry::posed(
            &Robot::panda(),
            &scene.robot.start_joints(),
            START_GRIPPER_WIDTH,
            scene.robot.base,
        )?)
    };
    let world = World::new(&scene, robot.as_ref())?;
    let camera = PinholeCamera::view(CameraView::Front, &scene, args.width, args.height)?;
    let options = RenderOptions {
        threads: args.threads,
        ..RenderOptions::default()
    };
    world.render(&camera, &options)?;
    let mut times = Vec::with_capacity(args.iterations.max(1) as usize);
    for _ in 0..args.iterations.max(1) {
        let start = Instant::now();
        let frame = world.render(&camera, &options)?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(frame);
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    let min = times[0];
    match args.format {
        Format::Json => print_json(&json!({
            "width": args.width, "height": args.height, "frames": times.len(),
            "threads": args.threads, "robot": !args.no_robot,
            "median_ms": median, "mean_ms": mean, "min_ms": min,
        }))?,
        Format::Human => outln!(
            "render {}×{} ({} frames): median {median:.3} ms, mean {mean:.3} ms, min {min:.3} ms",
            args.width,
            args.height,
            times.len()
        ),
    }
    Ok(Outcome::Ok)
}
