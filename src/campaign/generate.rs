//! Candidate test scenes, sampled VLATest-style, for the four tasks.
//!
//! A test case is a [`Scene`] with a task (`pick_up` A, `move_to` A near B, `put_on` A on B,
//! `put_into` A into B), objects from the embedded catalog (its sizes, masses, frictions and
//! colours), a lighting intensity and a camera. Case `k` of a task is a pure function of
//! `(seed, task, k, profile)` and [`GENERATOR_VERSION`]: a shard can regenerate its own
//! cases, and a pool is reproduced from its index alone.
//!
//! # What is sampled, per profile
//!
//! | | `wide` (VLATest's ranges) | `narrow` (training-like) |
//! |---|---|---|
//! | objects, `pick_up` | 1–4 (A + 0–3 distractors) | 2–3 (A + 1–2 distractors) |
//! | objects, other tasks | 2–5 (A, B + 0–3 distractors) | 3–4 (A, B + 1–2 distractors) |
//! | yaw | 50 % upright (yaw 0), 50 % uniform in [−π, π) | upright (yaw 0) |
//! | object centres | x ∈ [0.25, 0.75] m, y ∈ [−0.35, 0.35] m | x ∈ [0.35, 0.65] m, y ∈ [−0.22, 0.22] m |
//! | lighting | default × log-uniform on [1/20, 20] | default × 1 |
//! | camera | default front camera shifted U[±5 cm] per camera axis, tilted and panned U[±5°] | default front camera |
//!
//! The counts are uniform integers, every object's yaw is drawn independently, and the
//! camera's roll is 0: the scene camera is `position` + `look_at` with the world's z up,
//! which has no place for a roll, and a roll would be lost on reading the scene back.
//! The default camera is `render`'s `front` view (from about (1.3, 0, 0.8) m onto the table
//! centre, 60°, 224 × 224 pixels); the jitter is applied in the camera's own frame
//! (`PinholeCamera::perturbed`) and written back as the jittered `position` and `look_at`.
//!
//! Constraints, in both profiles:
//! - A is graspable: not a container, and narrower than the gripper's 8 cm opening along
//!   its narrow side ([`is_graspable`]). B for `put_on` is a support: a flat box or disc at
//!   most 4 cm high with room for A on top ([`is_support`]); for `put_into` a container
//!   whose opening A fits into ([`fits_into`]); for `move_to` any other object.
//! - Every object is a different catalog kind, so "the can" names one object; object ids
//!   are the kinds.
//! - Footprints (discs for cylinders and spheres, turned rectangles for boxes and
//!   containers) keep a minimum gap, edge to edge, between every two objects:
//!   0.15 m for `move_to` and 0.05 m for `put_on` (VLATest's spacings), 0.03 m for
//!   `pick_up` and `put_into`, where VLATest sets none and objects overlap.
//!   For `move_to`, A also starts farther from B than the checker's "near" threshold.
//! - Every object stands on the table, its centre within the Panda's reach (`sim::checks`'
//!   [`PANDA_REACH`] less 5 cm), its footprint at least 15 cm from the robot's base axis.
//! - The scene passes `Scene::problems` and has no `scene_warnings` (overlaps, floating,
//!   sunk, off the table, out of reach): it is checked, not assumed.
//!
//! Rejection sampling: each object gets up to 200 placements and each draw of kinds up to
//! 32 layouts; after that the kinds are drawn again (same object count), up to 8 times.
//! A case that still cannot be laid out is a [`GenerateError::Unsatisfiable`], never a bad
//! scene.
//! Lengths, angles and the lighting factor are rounded to 1e-6 so files stay readable; the
//! checks run on the rounded scene.

use serde::{Deserialize, Serialize};

use crate::exec::geometry::MAX_OPENING;
use crate::render::camera::{CameraView, PinholeCamera};
use crate::render::perturb::{CameraPerturbation, Perturbation, PerturbationRanges};
use crate::rng::SplitMix64;
use crate::scene::{Camera, Lighting, Scene, SceneObject, Shape, TaskSpec};
use crate::sim::catalog::{Catalog, CatalogEntry};
use crate::sim::checks::{PANDA_REACH, scene_warnings};
use crate::sim::tasks::NEAR_MARGIN;
use crate::task::TaskKind;

/// Version of the sampling procedure. Bump it whenever the same request would give
/// different scenes (ranges, draw order, catalog use), so recorded pools stay reproducible.
pub const GENERATOR_VERSION: u32 = 2;

/// Most cases per task one request may ask for.
pub const MAX_COUNT: usize = 100_000;

/// Placements tried per object before the layout starts over.
const MAX_PLACEMENTS: usize = 200;

/// Layouts tried per draw of object kinds.
const MAX_LAYOUTS: usize = 32;

/// Draws of object kinds per case before giving up.
const MAX_COMPOSITIONS: usize = 8;

/// Margin kept inside the arm's reach, metres: the reach is measured to the object's centre
/// and a grasp needs the wrist a little beyond it.
const REACH_MARGIN: f64 = 0.05;

/// Clearance between any footprint and the robot's base axis, metres: the arm cannot work
/// on top of its own base.
const BASE_CLEARANCE: f64 = 0.15;

/// Highest top a support for `put_on` may have, metres (plates, trays, boards).
const SUPPORT_MAX_HEIGHT: f64 = 0.04;

/// Room left between A and a container's inner walls, metres.
const CONTAINER_CLEARANCE: f64 = 0.01;

/// Camera image size of generated scenes, pixels (what VLA policies take).
const IMAGE_SIDE: u32 = 224;

/// Field of view of generated scenes' camera, degrees (the renderer's default).
const FOV_DEG: f64 = 60.0;

/// Which distribution the scenes are drawn from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// VLATest's full ranges: many distractors, random yaw, strong lighting and camera changes.
    Wide,
    /// A training-like distribution: few distractors, upright, default lighting and camera,
    /// objects in a smaller central region.
    Narrow,
    /// The wide layouts with the default lighting and camera: case `k` of a seed has the
    /// same objects, poses and instruction as in `wide` (the perturbation draws a stream of
    /// its own), so the two pools measure what lighting and the camera alone cost.
    #[serde(rename = "wide-default-view")]
    WideDefaultView,
}

impl Profile {
    /// The spelling used on the command line and in index files.
    pub fn as_str(self) -> &'static str {
        match self {
            Profile::Wide => "wide",
            Profile::Narrow => "narrow",
            Profile::WideDefaultView => "wide-default-view",
        }
    }

    /// The exact ranges of this profile (see the module documentation).
    pub fn ranges(self) -> ProfileRanges {
        match self {
            Profile::Wide => ProfileRanges {
                objects_pick_up: (1, 4),
                objects_with_target: (2, 5),
                random_yaw_probability: 0.5,
                region_x: (0.25, 0.75),
                region_y: (-0.35, 0.35),
                perturbation: PerturbationRanges::VLATEST,
            },
            Profile::Narrow => ProfileRanges {
                objects_pick_up: (2, 3),
                objects_with_target: (3, 4),
                random_yaw_probability: 0.0,
                region_x: (0.35, 0.65),
                region_y: (-0.22, 0.22),
                perturbation: PerturbationRanges::NONE,
            },
            Profile::WideDefaultView => ProfileRanges {
                perturbation: PerturbationRanges::NONE,
                ..Profile::Wide.ranges()
            },
        }
    }
}

impl std::fmt::Display for Profile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The ranges a profile samples from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileRanges {
    /// Objects in a `pick_up` scene, inclusive bounds (A and the distractors).
    pub objects_pick_up: (usize, usize),
    /// Objects in a scene with a target, inclusive bounds (A, B and the distractors).
    pub objects_with_target: (usize, usize),
    /// Chance that an object gets a uniform yaw in [−π, π) rather than yaw 0.
    pub random_yaw_probability: f64,
    /// Range of object centres along x, metres.
    pub region_x: (f64, f64),
    /// Range of object centres along y, metres.
    pub region_y: (f64, f64),
    /// Lighting factor and camera jitter (the roll is always 0, see the module docs).
    pub perturbation: PerturbationRanges,
}

impl ProfileRanges {
    /// The inclusive object-count bounds for `task`.
    pub fn objects(&self, task: TaskKind) -> (usize, usize) {
        if task.has_target() {
            self.objects_with_target
        } else {
            self.objects_pick_up
        }
    }
}

/// The smallest edge-to-edge gap between two objects' footprints in a `task` scene, metres.
pub fn min_spacing(task: TaskKind) -> f64 {
    match task {
        TaskKind::MoveTo => 0.15,
        TaskKind::PutOn => 0.05,
        // VLATest sets none; a gap wider than a finger keeps every object graspable.
        TaskKind::PickUp | TaskKind::PutInto => 0.03,
    }
}

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct GenerateRequest {
    /// The tasks, in output order; `count` cases each.
    pub tasks: Vec<TaskKind>,
    /// Cases per task, 1..=[`MAX_COUNT`].
    pub count: usize,
    /// The seed of the whole pool.
    pub seed: u64,
    /// The distribution.
    pub profile: Profile,
}

/// One generated test case.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratedScene {
    /// `<task>_<k:05>`, e.g. `put_on_00042`.
    pub id: String,
    /// The task.
    pub task: TaskKind,
    /// k: the case's index within its task.
    pub index: usize,
    /// The scene, task and camera included.
    pub scene: Scene,
    /// What was applied to the default lighting and camera (already part of `scene`;
    /// recorded so the index can say it).
    pub perturbation: Perturbation,
}

impl GeneratedScene {
    /// The file name of the case: `<id>.scene.json`.
    pub fn file_name(&self) -> String {
        format!("{}.scene.json", self.id)
    }

    /// The case's bytes on disk: the scene's pretty JSON and a newline.
    pub fn to_file_bytes(&self) -> Vec<u8> {
        let mut text = self.scene.to_json_string();
        text.push('\n');
        text.into_bytes()
    }

    /// The case's line of the index.
    pub fn entry(&self) -> IndexEntry {
        let task = self.scene.task.as_ref();
        IndexEntry {
            id: self.id.clone(),
            task: self.task,
            index: self.index,
            file: self.file_name(),
            object: task.map(|t| t.object.clone()).unwrap_or_default(),
            target: task.and_then(|t| t.target.clone()),
            instruction: task.map(|t| t.instruction.clone()).unwrap_or_default(),
            object_count: self.scene.objects.len(),
            lighting: self.scene.lighting.intensity,
            camera_jitter: self.perturbation.camera,
        }
    }
}

/// The parameters that fix a pool; two runs with equal parameters write identical files.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct IndexParams {
    /// [`GENERATOR_VERSION`] of the run that wrote the pool.
    pub generator_version: u32,
    /// The seed.
    pub seed: u64,
    /// The profile.
    pub profile: Profile,
    /// Cases per task.
    pub count: usize,
    /// The tasks, in order.
    pub tasks: Vec<TaskKind>,
}

impl IndexParams {
    /// The parameters of `request` under this generator.
    pub fn of(request: &GenerateRequest) -> IndexParams {
        IndexParams {
            generator_version: GENERATOR_VERSION,
            seed: request.seed,
            profile: request.profile,
            count: request.count,
            tasks: request.tasks.clone(),
        }
    }

    /// The parameters in words, for messages.
    pub fn describe(&self) -> String {
        let tasks: Vec<&str> = self.tasks.iter().map(|t| t.as_str()).collect();
        format!(
            "generator v{}, seed {}, profile {}, count {}, tasks {}",
            self.generator_version,
            self.seed,
            self.profile,
            self.count,
            tasks.join(",")
        )
    }
}

/// One case in `index.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct IndexEntry {
    /// The case id.
    pub id: String,
    /// Its task.
    pub task: TaskKind,
    /// k within the task.
    pub index: usize,
    /// The scene file, relative to the index.
    pub file: String,
    /// Id of A.
    pub object: String,
    /// Id of B, for tasks with a target.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<String>,
    /// The instruction given to the policy.
    pub instruction: String,
    /// Objects in the scene, A and B included.
    pub object_count: usize,
    /// The scene's lighting intensity (1 = default).
    pub lighting: f64,
    /// The jitter applied to the default camera.
    pub camera_jitter: CameraPerturbation,
}

/// `index.json` of a generated pool: its parameters and every case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct PoolIndex {
    /// What fixes the pool.
    #[serde(flatten)]
    pub params: IndexParams,
    /// Every case, tasks in request order, k ascending.
    pub cases: Vec<IndexEntry>,
}

/// Why scenes could not be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error, miette::Diagnostic)]
pub enum GenerateError {
    /// The count is 0 or above [`MAX_COUNT`].
    #[error("count {count} is out of range: ask for 1 to {max} cases per task")]
    #[diagnostic(
        code(generate::count),
        help("split a larger pool into several seeds or output directories")
    )]
    Count {
        /// The count asked for.
        count: usize,
        /// [`MAX_COUNT`].
        max: usize,
    },
    /// No task was asked for.
    #[error("no task to generate scenes for")]
    #[diagnostic(
        code(generate::no_task),
        help("name pick_up, move_to, put_on, put_into or all")
    )]
    NoTask,
    /// The catalog has no object that can play a role of the task.
    #[error("the object catalog has no {what} for a {task} scene")]
    #[diagnostic(
        code(generate::catalog),
        help("assets/objects.json needs graspable objects, supports (plates) and containers")
    )]
    NoCandidates {
        /// The task.
        task: TaskKind,
        /// The missing role, e.g. "container that a graspable object fits into".
        what: &'static str,
    },
    /// No layout met the constraints within the attempt bound.
    #[error(
        "could not lay out {task} case {index} ({profile} profile) in {attempts} attempts: the objects do not fit the region with the required spacing"
    )]
    #[diagnostic(
        code(generate::unsatisfiable),
        help("this is a generator bug for the built-in profiles; please report the seed")
    )]
    Unsatisfiable {
        /// The task.
        task: TaskKind,
        /// The case index.
        index: usize,
        /// The profile.
        profile: Profile,
        /// Layouts tried.
        attempts: usize,
    },
}

/// Every case of `request`: for each task in order, cases 0..count.
///
/// Holds the whole pool in memory; [`generate_case`] makes one case at a time (what the CLI
/// uses to stream large pools to disk).
pub fn generate(request: &GenerateRequest) -> Result<Vec<GeneratedScene>, GenerateError> {
    check_request(request)?;
    let catalog = Catalog::embedded();
    let mut out = Vec::with_capacity(request.tasks.len() * request.count);
    for &task in &request.tasks {
        for k in 0..request.count {
            out.push(case_with(&catalog, task, k, request.seed, request.profile)?);
        }
    }
    Ok(out)
}

/// Validate a request's task list and count.
pub fn check_request(request: &GenerateRequest) -> Result<(), GenerateError> {
    if request.tasks.is_empty() {
        return Err(GenerateError::NoTask);
    }
    if request.count == 0 || request.count > MAX_COUNT {
        return Err(GenerateError::Count {
            count: request.count,
            max: MAX_COUNT,
        });
    }
    Ok(())
}

/// Case `index` of `task` in the pool of `seed` and `profile`: depends on nothing else.
pub fn generate_case(
    task: TaskKind,
    index: usize,
    seed: u64,
    profile: Profile,
) -> Result<GeneratedScene, GenerateError> {
    case_with(Catalog::shared(), task, index, seed, profile)
}

/// The seed of one case: the pool seed, the task and k mixed through SplitMix64, so
/// neighbouring seeds and indices give unrelated streams.
fn case_seed(seed: u64, task: TaskKind, index: usize) -> u64 {
    let salt = match task {
        TaskKind::PickUp => 0x7069_636b_5f75_7001,
        TaskKind::MoveTo => 0x6d6f_7665_5f74_6f02,
        TaskKind::PutOn => 0x7075_745f_6f6e_0003,
        TaskKind::PutInto => 0x7075_745f_696e_7404,
    };
    let task_stream = SplitMix64::new(seed ^ salt).next_u64();
    SplitMix64::new(task_stream ^ (index as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)).next_u64()
}

/// A role-holding catalog entry in a scene being composed.
struct Member<'a> {
    entry: &'a CatalogEntry,
    id: String,
}

fn case_with(
    catalog: &Catalog,
    task: TaskKind,
    index: usize,
    seed: u64,
    profile: Profile,
) -> Result<GeneratedScene, GenerateError> {
    let ranges = profile.ranges();
    let mut rng = SplitMix64::new(case_seed(seed, task, index));
    // Separate streams for the perturbation, the wording and the layout, drawn first, so
    // the number of rejected layouts never shifts the lighting, camera or instruction.
    let perturbation = jitter(rng.next_u64(), &ranges.perturbation);
    let paraphrase = rng.next_below(PARAPHRASES as u64) as usize;
    let mut layout_rng = SplitMix64::new(rng.next_u64());

    let camera = jittered_camera(&perturbation.camera);
    let spacing = min_spacing(task);
    // Some draws of kinds cannot be laid out at all (three large containers with move_to's
    // 15 cm gaps in the narrow region): after a bounded number of layouts the kinds are drawn
    // again, keeping the object count, so such a case shifts the kind mix slightly rather than
    // failing.
    for _ in 0..MAX_COMPOSITIONS {
        let members = compose(catalog, task, &ranges, &mut layout_rng)?;
        let instruction = instruction(task, paraphrase, &members);
        let task_spec = TaskSpec {
            kind: task,
            object: members[0].id.clone(),
            target: task.has_target().then(|| members[1].id.clone()),
            instruction,
        };
        for _ in 0..MAX_LAYOUTS {
            let Some(objects) = layout(&members, &ranges, spacing, &mut layout_rng) else {
                continue;
            };
            let mut scene = Scene::with_objects(objects);
            scene.task = Some(task_spec.clone());
            scene.camera = camera.clone();
            scene.lighting = Lighting {
                intensity: round6(Lighting::default().intensity * perturbation.lighting_scale),
            };
            if acceptable(&scene, task) {
                return Ok(GeneratedScene {
                    id: format!("{task}_{index:05}"),
                    task,
                    index,
                    scene,
                    perturbation,
                });
            }
        }
    }
    Err(GenerateError::Unsatisfiable {
        task,
        index,
        profile,
        attempts: MAX_COMPOSITIONS * MAX_LAYOUTS,
    })
}

/// The lighting factor and camera jitter of a case, roll zeroed (the scene camera cannot
/// hold one) and rounded like every other number of the file.
fn jitter(seed: u64, ranges: &PerturbationRanges) -> Perturbation {
    let mut p = Perturbation::sample(seed, ranges);
    p.camera.rotation_deg[2] = 0.0;
    p.lighting_scale = round6(p.lighting_scale);
    p.camera.shift = p.camera.shift.map(round6);
    p.camera.rotation_deg = p.camera.rotation_deg.map(round6);
    p
}

/// The default scene camera (the renderer's `front` view of the default table) moved by
/// `jitter`, as a scene camera block. `None` only if the renderer refuses the camera, which
/// cannot happen for the bounded jitters of the profiles.
fn jittered_camera(jitter: &CameraPerturbation) -> Option<Camera> {
    let base = Scene::with_objects(Vec::new());
    let front = PinholeCamera::view(CameraView::Front, &base, IMAGE_SIDE, IMAGE_SIDE).ok()?;
    let t = &base.table;
    let target = nalgebra::Point3::new(t.center[0], t.center[1], t.top_z);
    let distance = (target - front.eye).norm();
    let moved = front.perturbed(jitter).ok()?;
    let forward = moved.rotation * nalgebra::Vector3::z();
    let look_at = moved.eye + forward * distance;
    Some(Camera {
        position: [moved.eye.x, moved.eye.y, moved.eye.z].map(round6),
        look_at: [look_at.x, look_at.y, look_at.z].map(round6),
        fov_deg: FOV_DEG,
        width: IMAGE_SIDE,
        height: IMAGE_SIDE,
    })
}

/// Whether a catalog entry can be picked up by the Panda's gripper: not a container, and
/// narrower than the 8 cm opening along its narrow side (the catalog test's criterion).
pub fn is_graspable(entry: &CatalogEntry) -> bool {
    if matches!(entry.shape, Shape::Container { .. }) {
        return false;
    }
    let h = entry.shape.half_extents();
    2.0 * h[0].min(h[1]) < MAX_OPENING
}

/// Whether `entry` is a support something can be put on: a flat box or disc (not a
/// container, not a sphere), at most 4 cm high, wide enough for a grasped object on top.
pub fn is_support(entry: &CatalogEntry) -> bool {
    let flat_top = matches!(entry.shape, Shape::Box { .. } | Shape::Cylinder { .. });
    let h = entry.shape.half_extents();
    flat_top && 2.0 * h[2] <= SUPPORT_MAX_HEIGHT && h[0].min(h[1]) >= MAX_OPENING
}

/// Whether `a`, at any yaw, fits on the support `b`'s top face.
fn fits_on(a: &CatalogEntry, b: &CatalogEntry) -> bool {
    let hb = b.shape.half_extents();
    bound_radius(&a.shape) <= hb[0].min(hb[1])
}

/// Whether `a`, at any yaw, fits into the container `b`'s opening with a centimetre to spare.
pub fn fits_into(a: &CatalogEntry, b: &CatalogEntry) -> bool {
    match b.shape {
        Shape::Container { size, wall } => {
            let inner_half = (size[0].min(size[1])) / 2.0 - wall;
            bound_radius(&a.shape) + CONTAINER_CLEARANCE <= inner_half
        }
        _ => false,
    }
}

/// Radius of the disc that holds the shape's footprint at any yaw.
fn bound_radius(shape: &Shape) -> f64 {
    match *shape {
        Shape::Cylinder { radius, .. } | Shape::Sphere { radius } => radius,
        _ => {
            let h = shape.half_extents();
            h[0].hypot(h[1])
        }
    }
}

/// Choose the objects: A first, B second (for tasks with a target), then distractors;
/// every one a different catalog kind.
fn compose<'a>(
    catalog: &'a Catalog,
    task: TaskKind,
    ranges: &ProfileRanges,
    rng: &mut SplitMix64,
) -> Result<Vec<Member<'a>>, GenerateError> {
    let entries = &catalog.objects;
    let (lo, hi) = ranges.objects(task);
    let total = lo + rng.next_below((hi - lo + 1) as u64) as usize;
    let pick = |rng: &mut SplitMix64, candidates: &[usize]| -> Option<usize> {
        (!candidates.is_empty())
            .then(|| candidates[rng.next_below(candidates.len() as u64) as usize])
    };
    let all: Vec<usize> = (0..entries.len()).collect();
    let graspable: Vec<usize> = all
        .iter()
        .copied()
        .filter(|&i| is_graspable(&entries[i]))
        .collect();
    let (a, b) = match task {
        TaskKind::PickUp => {
            let a = pick(rng, &graspable).ok_or(GenerateError::NoCandidates {
                task,
                what: "graspable object",
            })?;
            (a, None)
        }
        TaskKind::MoveTo => {
            let a = pick(rng, &graspable).ok_or(GenerateError::NoCandidates {
                task,
                what: "graspable object",
            })?;
            let others: Vec<usize> = all.iter().copied().filter(|&i| i != a).collect();
            let b = pick(rng, &others).ok_or(GenerateError::NoCandidates {
                task,
                what: "second object",
            })?;
            (a, Some(b))
        }
        TaskKind::PutOn | TaskKind::PutInto => {
            type Fits = fn(&CatalogEntry, &CatalogEntry) -> bool;
            let (is_b, fits, what): (fn(&CatalogEntry) -> bool, Fits, &'static str) =
                if task == TaskKind::PutOn {
                    (
                        is_support,
                        fits_on,
                        "support that a graspable object fits on",
                    )
                } else {
                    (
                        |e| matches!(e.shape, Shape::Container { .. }),
                        fits_into,
                        "container that a graspable object fits into",
                    )
                };
            // Only Bs that some graspable A fits, so the second pick never comes up empty.
            let bs: Vec<usize> = all
                .iter()
                .copied()
                .filter(|&i| {
                    is_b(&entries[i])
                        && graspable
                            .iter()
                            .any(|&a| a != i && fits(&entries[a], &entries[i]))
                })
                .collect();
            let b = pick(rng, &bs).ok_or(GenerateError::NoCandidates { task, what })?;
            let as_: Vec<usize> = graspable
                .iter()
                .copied()
                .filter(|&a| a != b && fits(&entries[a], &entries[b]))
                .collect();
            let a = pick(rng, &as_).ok_or(GenerateError::NoCandidates { task, what })?;
            (a, Some(b))
        }
    };
    let mut chosen = vec![a];
    chosen.extend(b);
    let rest: Vec<usize> = all
        .iter()
        .copied()
        .filter(|i| !chosen.contains(i))
        .collect();
    let distractors = total.saturating_sub(chosen.len());
    for j in rng.sample(rest.len(), distractors) {
        chosen.push(rest[j]);
    }
    let mut members: Vec<Member<'a>> = Vec::with_capacity(chosen.len());
    for i in chosen {
        let entry = &entries[i];
        let mut id = object_id(&entry.kind);
        // Kinds are distinct, but two could still map to one identifier.
        while members.iter().any(|m| m.id == id) {
            id.push('_');
        }
        members.push(Member { entry, id });
    }
    Ok(members)
}

/// A program identifier from a catalog kind: lower case, anything else than letters and
/// digits turned into `_`, and a leading `_` before a digit.
fn object_id(kind: &str) -> String {
    let mut id: String = kind
        .trim()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect();
    if id.is_empty() || id.starts_with(|c: char| c.is_ascii_digit()) {
        id.insert(0, '_');
    }
    id
}

/// The readable name of a kind in instructions.
pub fn readable_name(kind: &str) -> String {
    match kind {
        // "sphere" is the catalog's geometric name; people say "ball".
        "sphere" => "ball".to_string(),
        other => other.replace('_', " "),
    }
}

/// Paraphrases per task (VLATest's 10).
const PARAPHRASES: usize = 10;

const PICK_UP: [&str; PARAPHRASES] = [
    "pick {a}",
    "pick up the {a}",
    "pick the {a} up",
    "grasp the {a}",
    "grab the {a}",
    "lift the {a}",
    "lift up the {a}",
    "take the {a}",
    "pick up the {a} from the table",
    "raise the {a} off the table",
];

const MOVE_TO: [&str; PARAPHRASES] = [
    "move {a} near {b}",
    "move the {a} near the {b}",
    "move the {a} close to the {b}",
    "move the {a} next to the {b}",
    "bring the {a} near the {b}",
    "bring the {a} close to the {b}",
    "put the {a} next to the {b}",
    "place the {a} beside the {b}",
    "take the {a} to the {b}",
    "set the {a} down near the {b}",
];

const PUT_ON: [&str; PARAPHRASES] = [
    "put {a} on {b}",
    "put the {a} on the {b}",
    "put the {a} onto the {b}",
    "place the {a} on the {b}",
    "place the {a} on top of the {b}",
    "put the {a} on top of the {b}",
    "set the {a} on the {b}",
    "move the {a} onto the {b}",
    "stack the {a} on the {b}",
    "pick up the {a} and put it on the {b}",
];

const PUT_INTO: [&str; PARAPHRASES] = [
    "put {a} into {b}",
    "put the {a} into the {b}",
    "put the {a} in the {b}",
    "place the {a} into the {b}",
    "place the {a} inside the {b}",
    "put the {a} inside the {b}",
    "drop the {a} into the {b}",
    "move the {a} into the {b}",
    "store the {a} in the {b}",
    "pick up the {a} and put it in the {b}",
];

/// The paraphrase templates of `task`; `{a}` is A's readable name, `{b}` B's.
pub fn paraphrases(task: TaskKind) -> &'static [&'static str; PARAPHRASES] {
    match task {
        TaskKind::PickUp => &PICK_UP,
        TaskKind::MoveTo => &MOVE_TO,
        TaskKind::PutOn => &PUT_ON,
        TaskKind::PutInto => &PUT_INTO,
    }
}

fn instruction(task: TaskKind, paraphrase: usize, members: &[Member<'_>]) -> String {
    let template = paraphrases(task)[paraphrase % PARAPHRASES];
    let a = readable_name(&members[0].entry.kind);
    let b = members
        .get(1)
        .filter(|_| task.has_target())
        .map(|m| readable_name(&m.entry.kind))
        .unwrap_or_default();
    template.replace("{a}", &a).replace("{b}", &b)
}

/// Place every member, largest footprint first (the hardest to fit), or `None` when one of
/// them found no free spot. Objects come back in member order (A, B, distractors).
fn layout(
    members: &[Member<'_>],
    ranges: &ProfileRanges,
    spacing: f64,
    rng: &mut SplitMix64,
) -> Option<Vec<SceneObject>> {
    let table = crate::scene::Table::default();
    let mut order: Vec<usize> = (0..members.len()).collect();
    order.sort_by(|&i, &j| {
        bound_radius(&members[j].entry.shape).total_cmp(&bound_radius(&members[i].entry.shape))
    });
    let mut placed: Vec<(usize, Footprint)> = Vec::with_capacity(members.len());
    let mut poses = vec![([0.0; 2], 0.0); members.len()];
    for &i in &order {
        let shape = &members[i].entry.shape;
        let spot = (0..MAX_PLACEMENTS).find_map(|_| {
            let yaw = if rng.next_f64() < ranges.random_yaw_probability {
                round6(rng.uniform(-std::f64::consts::PI, std::f64::consts::PI))
            } else {
                0.0
            };
            let xy = [
                round6(rng.uniform(ranges.region_x.0, ranges.region_x.1)),
                round6(rng.uniform(ranges.region_y.0, ranges.region_y.1)),
            ];
            let fp = Footprint::of(shape, xy, yaw);
            let free = on_table_and_reachable(&fp, &table)
                && placed.iter().all(|(_, other)| fp.gap(other) >= spacing);
            free.then_some((xy, yaw, fp))
        })?;
        poses[i] = (spot.0, spot.1);
        placed.push((i, spot.2));
    }
    Some(
        members
            .iter()
            .zip(poses)
            .map(|(m, (xy, yaw))| {
                let mut o = m.entry.scene_object(&m.id, xy, yaw, table.top_z);
                o.pose.position = o.pose.position.map(round6);
                o
            })
            .collect(),
    )
}

/// The footprint lies on the table, its centre within reach, and clear of the robot's base.
fn on_table_and_reachable(fp: &Footprint, table: &crate::scene::Table) -> bool {
    let c = fp.centre();
    let r = fp.bound_radius();
    let on_table = (c[0] - table.center[0]).abs() + r <= table.size[0] / 2.0
        && (c[1] - table.center[1]).abs() + r <= table.size[1] / 2.0;
    // The default robot stands at the origin; generated scenes never move it.
    let d = c[0].hypot(c[1]);
    on_table && d <= PANDA_REACH - REACH_MARGIN && d - r >= BASE_CLEARANCE
}

/// The final checks on a rounded scene: the loader's validation, no plausibility warnings,
/// and for `move_to` a start that is not already "near" by the checker's measure.
fn acceptable(scene: &Scene, task: TaskKind) -> bool {
    if !scene.problems().is_empty() || !scene_warnings(scene).is_empty() {
        return false;
    }
    if task == TaskKind::MoveTo
        && let Some(spec) = &scene.task
        && let (Some(a), Some(b)) = (
            scene.object(&spec.object),
            spec.target.as_deref().and_then(|t| scene.object(t)),
        )
    {
        let ha = a.shape.half_extents();
        let hb = b.shape.half_extents();
        let threshold = ha[0].hypot(ha[1]) + hb[0].hypot(hb[1]) + NEAR_MARGIN;
        let d = (a.pose.position[0] - b.pose.position[0])
            .hypot(a.pose.position[1] - b.pose.position[1]);
        return d >= threshold;
    }
    true
}

fn round6(v: f64) -> f64 {
    let r = (v * 1e6).round() / 1e6;
    // No "-0.0" in files: the same scene must print the same bytes.
    if r == 0.0 { 0.0 } else { r }
}

/// An object's outline on the table: a disc (cylinders, spheres) or a turned rectangle
/// (boxes, containers).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Footprint {
    Disc {
        centre: [f64; 2],
        radius: f64,
    },
    Rect {
        centre: [f64; 2],
        half: [f64; 2],
        yaw: f64,
    },
}

impl Footprint {
    fn of(shape: &Shape, centre: [f64; 2], yaw: f64) -> Footprint {
        match *shape {
            Shape::Cylinder { radius, .. } | Shape::Sphere { radius } => {
                Footprint::Disc { centre, radius }
            }
            _ => {
                let h = shape.half_extents();
                Footprint::Rect {
                    centre,
                    half: [h[0], h[1]],
                    yaw,
                }
            }
        }
    }

    fn centre(&self) -> [f64; 2] {
        match *self {
            Footprint::Disc { centre, .. } | Footprint::Rect { centre, .. } => centre,
        }
    }

    fn bound_radius(&self) -> f64 {
        match *self {
            Footprint::Disc { radius, .. } => radius,
            Footprint::Rect { half, .. } => half[0].hypot(half[1]),
        }
    }

    /// Distance from `p` to the outline, 0 inside (for rectangles; discs are signed).
    fn point_distance(&self, p: [f64; 2]) -> f64 {
        match *self {
            Footprint::Disc { centre, radius } => {
                (p[0] - centre[0]).hypot(p[1] - centre[1]) - radius
            }
            Footprint::Rect { centre, half, yaw } => {
                let (s, c) = yaw.sin_cos();
                let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
                let lx = (c * dx + s * dy).abs() - half[0];
                let ly = (-s * dx + c * dy).abs() - half[1];
                lx.max(0.0).hypot(ly.max(0.0))
            }
        }
    }

    /// The rectangle's unit axes (x, y) in the world.
    fn axes(yaw: f64) -> [[f64; 2]; 2] {
        let (s, c) = yaw.sin_cos();
        [[c, s], [-s, c]]
    }

    fn corners(centre: [f64; 2], half: [f64; 2], yaw: f64) -> [[f64; 2]; 4] {
        let [ax, ay] = Footprint::axes(yaw);
        let mut out = [[0.0; 2]; 4];
        for (k, (sx, sy)) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
            .into_iter()
            .enumerate()
        {
            out[k] = [
                centre[0] + sx * half[0] * ax[0] + sy * half[1] * ay[0],
                centre[1] + sx * half[0] * ax[1] + sy * half[1] * ay[1],
            ];
        }
        out
    }

    /// Edge-to-edge distance between two outlines; ≤ 0 when they touch or overlap.
    fn gap(&self, other: &Footprint) -> f64 {
        match (*self, *other) {
            (Footprint::Disc { centre, radius }, o) | (o, Footprint::Disc { centre, radius }) => {
                o.point_distance(centre) - radius
            }
            (
                Footprint::Rect {
                    centre: ca,
                    half: ha,
                    yaw: ya,
                },
                Footprint::Rect {
                    centre: cb,
                    half: hb,
                    yaw: yb,
                },
            ) => {
                // Separating axes: overlapping rectangles share no separating axis.
                let (axa, axb) = (Footprint::axes(ya), Footprint::axes(yb));
                let d = [cb[0] - ca[0], cb[1] - ca[1]];
                let dot = |u: [f64; 2], v: [f64; 2]| u[0] * v[0] + u[1] * v[1];
                let separated = axa.iter().chain(axb.iter()).any(|&n| {
                    let ra = ha[0] * dot(axa[0], n).abs() + ha[1] * dot(axa[1], n).abs();
                    let rb = hb[0] * dot(axb[0], n).abs() + hb[1] * dot(axb[1], n).abs();
                    dot(d, n).abs() > ra + rb
                });
                if !separated {
                    return -1.0;
                }
                // Apart, the nearest points of two convex polygons include a corner of one.
                let from_a = Footprint::corners(ca, ha, ya)
                    .into_iter()
                    .map(|p| other.point_distance(p));
                let from_b = Footprint::corners(cb, hb, yb)
                    .into_iter()
                    .map(|p| self.point_distance(p));
                from_a.chain(from_b).fold(f64::INFINITY, f64::min)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::catalog::object;

    fn request(tasks: &[TaskKind], count: usize, seed: u64, profile: Profile) -> GenerateRequest {
        GenerateRequest {
            tasks: tasks.to_vec(),
            count,
            seed,
            profile,
        }
    }

    /// A few hundred scenes of every task and profile, generated once per test.
    fn pool(profile: Profile, count: usize) -> Vec<GeneratedScene> {
        generate(&request(&TaskKind::ALL, count, 11, profile)).expect("generates")
    }

    fn fp(o: &SceneObject) -> Footprint {
        Footprint::of(
            &o.shape,
            [o.pose.position[0], o.pose.position[1]],
            o.pose.yaw,
        )
    }

    #[test]
    fn same_request_same_scenes_and_case_k_depends_only_on_seed_and_k() {
        let r = request(&TaskKind::ALL, 12, 5, Profile::Wide);
        let a = generate(&r).unwrap();
        let b = generate(&r).unwrap();
        assert_eq!(a, b);
        assert!(
            a.iter()
                .zip(&b)
                .all(|(x, y)| x.to_file_bytes() == y.to_file_bytes())
        );
        // A shard regenerates case 7 of put_on alone; a bigger pool contains the same case.
        let alone = generate_case(TaskKind::PutOn, 7, 5, Profile::Wide).unwrap();
        let bigger = generate(&request(&[TaskKind::PutOn], 30, 5, Profile::Wide)).unwrap();
        assert_eq!(bigger[7], alone);
        assert!(a.contains(&alone));
        // Another seed gives other scenes.
        let other = generate_case(TaskKind::PutOn, 7, 6, Profile::Wide).unwrap();
        assert_ne!(other.scene, alone.scene);
        assert_eq!(alone.id, "put_on_00007");
    }

    #[test]
    fn bad_requests_are_refused() {
        let zero = request(&[TaskKind::PickUp], 0, 1, Profile::Wide);
        assert!(matches!(generate(&zero), Err(GenerateError::Count { .. })));
        let huge = request(&[TaskKind::PickUp], MAX_COUNT + 1, 1, Profile::Wide);
        assert!(matches!(generate(&huge), Err(GenerateError::Count { .. })));
        let none = request(&[], 3, 1, Profile::Wide);
        assert_eq!(generate(&none), Err(GenerateError::NoTask));
    }

    /// Everything that must hold of every scene of every profile.
    fn check_invariants(cases: &[GeneratedScene], profile: Profile) {
        let ranges = profile.ranges();
        for case in cases {
            let s = &case.scene;
            let id = &case.id;
            // The loader reads the file back to the same scene, and nothing is odd about it.
            let back = Scene::from_json_str(&s.to_json_string(), id).expect("loads");
            assert_eq!(&back, s, "{id}");
            assert_eq!(scene_warnings(s), vec![], "{id}");
            let task = s.task.as_ref().expect("task");
            assert_eq!(task.kind, case.task);
            let (lo, hi) = ranges.objects(case.task);
            assert!((lo..=hi).contains(&s.objects.len()), "{id}");
            // Distinct kinds, so the instruction's names are unambiguous.
            let mut kinds: Vec<&str> = s.objects.iter().map(|o| o.kind.as_str()).collect();
            kinds.sort_unstable();
            kinds.dedup();
            assert_eq!(kinds.len(), s.objects.len(), "{id}");
            // Catalog properties, unchanged.
            for o in &s.objects {
                let e = object(&o.kind).expect("catalog kind");
                assert_eq!(
                    (&o.shape, o.mass, o.friction, o.color),
                    (&e.shape, e.mass, e.friction, e.color),
                    "{id}"
                );
                let [x, y, _] = o.pose.position;
                assert!((ranges.region_x.0..=ranges.region_x.1).contains(&x), "{id}");
                assert!((ranges.region_y.0..=ranges.region_y.1).contains(&y), "{id}");
                if ranges.random_yaw_probability == 0.0 {
                    assert_eq!(o.pose.yaw, 0.0, "{id}");
                }
                assert!(x.hypot(y) <= PANDA_REACH, "{id}");
            }
            // Spacing between every two footprints.
            let spacing = min_spacing(case.task);
            for (i, a) in s.objects.iter().enumerate() {
                for b in &s.objects[i + 1..] {
                    let g = fp(a).gap(&fp(b));
                    assert!(g >= spacing - 1e-9, "{id}: {} {} gap {g}", a.id, b.id);
                }
            }
            // Roles.
            let a = object(&s.object(&task.object).unwrap().kind).unwrap();
            assert!(is_graspable(&a), "{id}: {} is not graspable", a.kind);
            assert!(
                task.instruction.contains(&readable_name(&a.kind)),
                "{id}: {}",
                task.instruction
            );
            if let Some(t) = &task.target {
                let b = object(&s.object(t).unwrap().kind).unwrap();
                assert!(task.instruction.contains(&readable_name(&b.kind)), "{id}");
                match case.task {
                    TaskKind::PutOn => assert!(is_support(&b) && fits_on(&a, &b), "{id}"),
                    TaskKind::PutInto => assert!(fits_into(&a, &b), "{id}"),
                    _ => {}
                }
            }
            // Perturbation within the profile's ranges, and what the scene carries.
            let p = &case.perturbation;
            let (l0, l1) = ranges.perturbation.lighting_scale;
            assert!((l0..=l1).contains(&p.lighting_scale), "{id}");
            assert_eq!(s.lighting.intensity, p.lighting_scale, "{id}");
            let m = ranges.perturbation.max_shift;
            assert!(p.camera.shift.iter().all(|v| v.abs() <= m), "{id}");
            let r = ranges.perturbation.max_rotation_deg;
            assert!(p.camera.rotation_deg.iter().all(|v| v.abs() <= r), "{id}");
            assert_eq!(p.camera.rotation_deg[2], 0.0, "{id}");
            assert!(s.camera.is_some(), "{id}");
        }
    }

    #[test]
    fn wide_scenes_are_valid_spaced_and_within_ranges() {
        let cases = pool(Profile::Wide, 200);
        assert_eq!(cases.len(), 800);
        check_invariants(&cases, Profile::Wide);
        // The ranges are used, not just respected.
        let counts: std::collections::BTreeSet<usize> = cases
            .iter()
            .filter(|c| c.task == TaskKind::PickUp)
            .map(|c| c.scene.objects.len())
            .collect();
        assert_eq!(counts.into_iter().collect::<Vec<_>>(), [1, 2, 3, 4]);
        let counts: std::collections::BTreeSet<usize> = cases
            .iter()
            .filter(|c| c.task == TaskKind::PutOn)
            .map(|c| c.scene.objects.len())
            .collect();
        assert_eq!(counts.into_iter().collect::<Vec<_>>(), [2, 3, 4, 5]);
        let objects: Vec<&SceneObject> = cases.iter().flat_map(|c| &c.scene.objects).collect();
        let upright = objects.iter().filter(|o| o.pose.yaw == 0.0).count() as f64;
        let share = upright / objects.len() as f64;
        assert!((0.4..0.6).contains(&share), "upright share {share}");
        let lighting: Vec<f64> = cases
            .iter()
            .map(|c| c.perturbation.lighting_scale)
            .collect();
        assert!(lighting.iter().any(|&l| l < 1.0) && lighting.iter().any(|&l| l > 10.0));
        let instructions: std::collections::BTreeSet<&str> = cases
            .iter()
            .filter(|c| c.task == TaskKind::PickUp)
            .filter_map(|c| c.scene.task.as_ref().map(|t| t.instruction.as_str()))
            .collect();
        assert!(instructions.len() > 20, "{instructions:?}");
    }

    #[test]
    fn the_default_view_profile_keeps_the_wide_layouts() {
        for task in TaskKind::ALL {
            for k in 0..20 {
                let wide = generate_case(task, k, 9, Profile::Wide).unwrap();
                let plain = generate_case(task, k, 9, Profile::WideDefaultView).unwrap();
                assert_eq!(wide.scene.objects, plain.scene.objects, "{}", wide.id);
                assert_eq!(wide.scene.task, plain.scene.task, "{}", wide.id);
                assert_eq!(plain.perturbation, Perturbation::default(), "{}", plain.id);
                assert_eq!(plain.scene.lighting.intensity, 1.0);
            }
        }
        assert_eq!(Profile::WideDefaultView.as_str(), "wide-default-view");
        let json = serde_json::to_string(&Profile::WideDefaultView).unwrap();
        assert_eq!(json, "\"wide-default-view\"");
    }

    #[test]
    fn narrow_scenes_are_upright_unperturbed_and_central() {
        let cases = pool(Profile::Narrow, 200);
        check_invariants(&cases, Profile::Narrow);
        let default_camera = jittered_camera(&CameraPerturbation::default());
        for c in &cases {
            assert_eq!(c.scene.lighting.intensity, 1.0);
            assert_eq!(c.perturbation, Perturbation::default());
            assert_eq!(c.scene.camera, default_camera);
            let distractors = c.scene.objects.len() - if c.task.has_target() { 2 } else { 1 };
            assert!((1..=2).contains(&distractors), "{}", c.id);
        }
    }

    #[test]
    fn roles_follow_the_catalog() {
        let graspable: Vec<&str> = ["cube", "small_box", "can", "bottle", "sphere", "apple"]
            .into_iter()
            .filter(|k| is_graspable(&object(k).unwrap()))
            .collect();
        assert_eq!(graspable.len(), 6);
        assert!(is_graspable(&object("sponge").unwrap()));
        for k in ["plate", "bowl", "basket", "open_box"] {
            assert!(!is_graspable(&object(k).unwrap()), "{k}");
        }
        assert!(is_support(&object("plate").unwrap()));
        for k in ["sponge", "cube", "bowl", "sphere"] {
            assert!(!is_support(&object(k).unwrap()), "{k}");
        }
        let can = object("can").unwrap();
        assert!(fits_into(&can, &object("bowl").unwrap()));
        assert!(!fits_into(&can, &object("plate").unwrap()));
    }

    #[test]
    fn footprint_gaps() {
        let disc = |x: f64, r: f64| Footprint::Disc {
            centre: [x, 0.0],
            radius: r,
        };
        let rect = |x: f64, yaw: f64| Footprint::Rect {
            centre: [x, 0.0],
            half: [0.1, 0.05],
            yaw,
        };
        assert!((disc(0.0, 0.1).gap(&disc(0.3, 0.1)) - 0.1).abs() < 1e-12);
        assert!((rect(0.0, 0.0).gap(&disc(0.3, 0.1)) - 0.1).abs() < 1e-12);
        assert!((disc(0.3, 0.1).gap(&rect(0.0, 0.0)) - 0.1).abs() < 1e-12);
        assert!((rect(0.0, 0.0).gap(&rect(0.3, 0.0)) - 0.1).abs() < 1e-12);
        // Turned a quarter, the second rectangle presents its narrow side.
        let g = rect(0.0, 0.0).gap(&rect(0.3, std::f64::consts::FRAC_PI_2));
        assert!((g - 0.15).abs() < 1e-9, "{g}");
        // A cross: no corner inside the other, still an overlap.
        let cross = Footprint::Rect {
            centre: [0.0, 0.0],
            half: [0.2, 0.01],
            yaw: 0.0,
        };
        let bar = Footprint::Rect {
            centre: [0.0, 0.0],
            half: [0.2, 0.01],
            yaw: std::f64::consts::FRAC_PI_2,
        };
        assert!(cross.gap(&bar) <= 0.0);
        // Turned 45°, the corner reaches 0.1·√2 ≈ 0.0707 along the diagonal.
        let sq = |x: f64, yaw: f64| Footprint::Rect {
            centre: [x, 0.0],
            half: [0.05, 0.05],
            yaw,
        };
        let g = sq(0.0, std::f64::consts::FRAC_PI_4).gap(&sq(0.2, 0.0));
        assert!((g - (0.2 - 0.05 - 0.05 * 2f64.sqrt())).abs() < 1e-9, "{g}");
    }

    #[test]
    fn move_to_starts_apart_and_index_entries_match_the_scene() {
        for c in generate(&request(&[TaskKind::MoveTo], 50, 3, Profile::Wide)).unwrap() {
            let e = c.entry();
            let t = c.scene.task.as_ref().unwrap();
            assert_eq!(e.object, t.object);
            assert_eq!(e.target, t.target);
            assert_eq!(e.file, format!("{}.scene.json", c.id));
            assert_eq!(e.object_count, c.scene.objects.len());
            assert!(acceptable(&c.scene, TaskKind::MoveTo));
        }
    }

    #[test]
    fn instructions_name_both_objects() {
        let members = [
            Member {
                entry: &object("sphere").unwrap(),
                id: "sphere".into(),
            },
            Member {
                entry: &object("open_box").unwrap(),
                id: "open_box".into(),
            },
        ];
        for k in 0..PARAPHRASES {
            let s = instruction(TaskKind::PutInto, k, &members);
            assert!(s.contains("ball") && s.contains("open box"), "{s}");
            assert!(!s.contains('{'), "{s}");
        }
        assert_eq!(instruction(TaskKind::PickUp, 0, &members), "pick ball");
        assert_eq!(object_id("Open Box"), "open_box");
        assert_eq!(object_id("3d"), "_3d");
    }
}
