//! `vlamotor render` (images of a scene) and `vlamotor bench render` (frame times).

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, ValueEnum};
use miette::{IntoDiagnostic, Result};
use serde_json::json;

use vlamotor::fsio::write_atomic;
use vlamotor::render::{
    CameraView, Perturbation, PerturbationRanges, PinholeCamera, RenderOptions, RobotGeometry,
    World,
};
use vlamotor::robot::Robot;
use vlamotor::scene::Scene;

/// The gripper opening drawn: scenes start with the gripper fully open (8 cm).
const START_GRIPPER_WIDTH: f64 = 0.08;

use super::Format;
use super::output::{Outcome, outln, print_json};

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
}

impl From<ViewArg> for CameraView {
    fn from(v: ViewArg) -> CameraView {
        match v {
            ViewArg::Scene => CameraView::Scene,
            ViewArg::Front => CameraView::Front,
            ViewArg::Top => CameraView::Top,
            ViewArg::Side => CameraView::Side,
        }
    }
}

/// Arguments of `vlamotor render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The scene to render.
    #[arg(long, value_name = "SCENE")]
    pub scene: PathBuf,
    /// Viewpoint.
    #[arg(long, value_enum, default_value_t)]
    pub camera: ViewArg,
    /// Image width in pixels (default: the scene camera's, or 224).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels (default: the scene camera's, or 224).
    #[arg(long)]
    pub height: Option<u32>,
    /// Where to write the RGB PNG.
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
    /// Apply a VLATest perturbation (lighting ×[1/20, 20], camera ±5 cm, ±5°) drawn from this seed.
    #[arg(long = "perturb-seed", value_name = "N")]
    pub perturb_seed: Option<u64>,
    /// Skip shadow rays.
    #[arg(long)]
    pub no_shadows: bool,
    /// Leave the robot out (it is drawn at the scene's start joints otherwise).
    #[arg(long)]
    pub no_robot: bool,
    /// Output format of the summary on stdout (`human` prints nothing on success).
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// Run `vlamotor render`.
pub fn run(args: RenderArgs) -> Result<Outcome> {
    let scene = Scene::from_path(&args.scene)?;
    let (camera, perturbation) = camera_for(
        &scene,
        args.camera,
        args.width,
        args.height,
        args.perturb_seed,
    )?;
    let robot = if args.no_robot {
        None
    } else {
        Some(start_arm(&scene, &args.scene)?)
    };
    let world = World::new(&scene, robot.as_ref())?;
    let options = RenderOptions {
        lighting_scale: perturbation.lighting_scale,
        shadows: !args.no_shadows,
        threads: 0,
    };
    let frame = world.render(&camera, &options)?;
    for w in &frame.warnings {
        eprintln!("{:?}", miette::Report::new(w.clone()));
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
            "perturbation": args.perturb_seed.map(|_| perturbation),
            "warnings": frame.warnings.iter().map(|w| w.to_string()).collect::<Vec<_>>(),
        }))?;
    }
    Ok(Outcome::Ok)
}

/// The scene's robot (its URDF, relative to the scene file, or the embedded Panda) at its
/// start joints with the gripper open.
fn start_arm(scene: &Scene, scene_path: &Path) -> Result<RobotGeometry> {
    let robot = match &scene.robot.urdf {
        Some(urdf) => {
            let path = scene_path
                .parent()
                .map_or_else(|| PathBuf::from(urdf), |dir| dir.join(urdf));
            Robot::from_urdf_path(&path, None).map_err(|e| {
                miette::miette!(
                    help = "the scene's robot.urdf is read relative to the scene file; pass --no-robot to render without it",
                    "{e}"
                )
            })?
        }
        None => Robot::panda(),
    };
    Ok(RobotGeometry::posed(
        &robot,
        &scene.robot.start_joints(),
        START_GRIPPER_WIDTH,
        scene.robot.base,
    )?)
}

/// The camera of a view at the requested size, perturbed when a seed is given.
fn camera_for(
    scene: &Scene,
    view: ViewArg,
    width: Option<u32>,
    height: Option<u32>,
    seed: Option<u64>,
) -> Result<(PinholeCamera, Perturbation)> {
    let scene_size = scene
        .camera
        .as_ref()
        .filter(|_| view == ViewArg::Scene)
        .map_or((224, 224), |c| (c.width, c.height));
    let (w, h) = (
        width.unwrap_or(scene_size.0),
        height.unwrap_or(scene_size.1),
    );
    let camera = PinholeCamera::view(view.into(), scene, w, h)?;
    let perturbation = seed.map_or_else(Perturbation::default, |s| {
        Perturbation::sample(s, &PerturbationRanges::VLATEST)
    });
    let camera = camera.perturbed(&perturbation.camera)?;
    Ok((camera, perturbation))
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
