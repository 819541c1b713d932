//! Failure abstraction and the built-in planner on fixed failed episodes: a policy that
//! closes the gripper above the cube, one that never moves, and a put-on whose release is
//! 16 cm off the plate (a program run in physics, converted to the policy's actions and
//! replayed as an episode). The abstraction and the planner's program are snapshots; each
//! snapshot's facts are also asserted, so a reviewer sees why it reads as it does.

use std::path::Path;

use vlamotor::agent::abstraction::{Abstraction, FailureKind, abstract_episode};
use vlamotor::agent::builtin::BuiltinPlanner;
use vlamotor::agent::planner::PlanContext;
use vlamotor::agent::trajectory::{replay, to_policy_actions};
use vlamotor::campaign::episode::{
    Action, Episode, EpisodeOptions, Observation, Policy, PolicyOutput, run_episode,
};
use vlamotor::check::{CheckOptions, check_text};
use vlamotor::exec::run::{RunOptions, run_program};
use vlamotor::lang::Form;
use vlamotor::scene::{Scene, TaskSpec};
use vlamotor::skills::Registry;

fn scene(path: &str) -> Scene {
    Scene::from_path(Path::new(path)).unwrap()
}

/// Moves the TCP to 4 cm above the task object's top and closes there.
struct ClosesAbove {
    object: String,
}

impl Policy for ClosesAbove {
    fn name(&self) -> &str {
        "closes-above"
    }
    fn version(&self) -> &str {
        "1"
    }
    fn reset(&mut self, _scene: &Scene, task: &TaskSpec) {
        self.object = task.object.clone();
    }
    fn act(&mut self, o: &Observation<'_>) -> Result<PolicyOutput, String> {
        let state = o.world.object(&self.object).ok_or("no object")?;
        let half = o
            .scene
            .object(&self.object)
            .ok_or("no object")?
            .shape
            .half_extents();
        let goal = [
            state.position[0],
            state.position[1],
            state.position[2] + half[2] + 0.04,
        ];
        let tcp = o.world.ee_pose().translation.vector;
        let d = [goal[0] - tcp.x, goal[1] - tcp.y, goal[2] - tcp.z];
        let there = d.iter().map(|v| v * v).sum::<f64>().sqrt() < 0.003;
        Ok(PolicyOutput {
            action: Action {
                delta: [d[0], d[1], d[2], 0.0, 0.0, 0.0],
                gripper: if there || o.step > 30 { 0.0 } else { 1.0 },
            },
            latent: None,
        })
    }
}

struct Idle;

impl Policy for Idle {
    fn name(&self) -> &str {
        "idle"
    }
    fn version(&self) -> &str {
        "1"
    }
    fn reset(&mut self, _scene: &Scene, _task: &TaskSpec) {}
    fn act(&mut self, _o: &Observation<'_>) -> Result<PolicyOutput, String> {
        Ok(PolicyOutput {
            action: Action::hold(1.0),
            latent: None,
        })
    }
}

fn abstraction(scene: &Scene, episode: &Episode) -> Abstraction {
    let failing = episode.report.failing();
    abstract_episode(
        scene,
        scene.task.as_ref().unwrap(),
        &episode.trace,
        episode.report.success_final,
        &failing,
    )
    .unwrap()
}

/// `program` run from the end of `episode`: it must repair the failure.
fn assert_repairs(scene: &Scene, episode: &Episode, program: &str, registry: &Registry) {
    let checked = check_text(
        program,
        Form::Dsl,
        registry,
        &CheckOptions {
            scene: Some(scene),
            ..CheckOptions::default()
        },
    )
    .program
    .unwrap();
    let run = run_program(
        &checked,
        scene,
        registry,
        &RunOptions {
            from_state: Some(episode.trace.final_state.clone()),
            ..RunOptions::default()
        },
    )
    .unwrap();
    assert!(run.success, "{program}\n{:#?}", run.feedback);
}

fn builtin_program(scene: &Scene, a: &Abstraction, registry: &Registry) -> String {
    let mut planner = BuiltinPlanner::default();
    let program = planner
        .compose(&PlanContext {
            scene,
            task: &a.task,
            registry,
            abstraction: a,
            holding: None,
            image_png: None,
            attempt: 1,
            previous: None,
        })
        .unwrap();
    let report = check_text(
        &program,
        Form::Dsl,
        registry,
        &CheckOptions {
            scene: Some(scene),
            ..CheckOptions::default()
        },
    );
    assert!(report.ok(), "{program}\n{:#?}", report.diagnostics);
    program
}

#[test]
fn closing_above_the_cube_is_a_missed_grasp() {
    let s = scene("examples/pick_up/cube.scene.json");
    let episode = run_episode(
        &s,
        &mut ClosesAbove {
            object: String::new(),
        },
        &EpisodeOptions {
            horizon: Some(40),
            ..EpisodeOptions::default()
        },
    )
    .unwrap();
    let a = abstraction(&s, &episode);
    assert_eq!(a.failure, Some(FailureKind::GraspMissed));
    let close = &a.facts.closes[0];
    assert!(
        (close.above_top - 0.04).abs() < 0.005,
        "closed about 4 cm above the top: {close:?}"
    );
    assert!(!a.facts.touched && !a.facts.held);
    assert!(a.recoverability.recoverable);
    assert!(a.subgoals[0].reached && !a.subgoals[1].reached);
    insta::assert_snapshot!("closes_above_abstraction", a.to_text());
    let registry = Registry::builtin();
    let program = builtin_program(&s, &a, &registry);
    insta::assert_snapshot!("closes_above_program", program);
    assert_repairs(&s, &episode, &program, &registry);
}

#[test]
fn an_idle_policy_never_reaches_the_object() {
    let s = scene("examples/move_to/sponge_near_bowl.scene.json");
    let episode = run_episode(
        &s,
        &mut Idle,
        &EpisodeOptions {
            horizon: Some(10),
            ..EpisodeOptions::default()
        },
    )
    .unwrap();
    let a = abstraction(&s, &episode);
    assert_eq!(a.failure, Some(FailureKind::NeverReached));
    assert!(a.subgoals.iter().all(|g| !g.reached));
    assert_eq!(a.subgoals.len(), 5, "reach, grasp, lift, carry, place");
    insta::assert_snapshot!("idle_abstraction", a.to_text());
    let registry = Registry::builtin();
    let program = builtin_program(&s, &a, &registry);
    insta::assert_snapshot!("idle_move_near_program", program);
    assert_repairs(&s, &episode, &program, &registry);
}

#[test]
fn a_release_off_the_plate_is_misaligned_and_the_program_corrects_it() {
    let s = scene("examples/put_on/coke_can_on_plate.scene.json");
    let registry = Registry::builtin();
    let text = "task put_on(coke_can, blue_plate)\nmove_to_pregrasp(coke_can)\nretry_grasp(coke_can)\nstabilize_grasp(coke_can)\nmove_to_preplace(blue_plate)\nplace_with_offset(blue_plate, dx: -16 cm, dz: -1 cm)\nrelease_object()\n";
    let checked = check_text(
        text,
        Form::Dsl,
        &registry,
        &CheckOptions {
            scene: Some(&s),
            ..CheckOptions::default()
        },
    )
    .program
    .unwrap();
    let run = run_program(
        &checked,
        &s,
        &registry,
        &RunOptions {
            record_period: Some(0.0),
            ..RunOptions::default()
        },
    )
    .unwrap();
    assert!(!run.success, "16 cm off the plate fails");
    // The interpreter's run as the policy's actions, replayed as an episode: the same failure.
    let actions = to_policy_actions(&run.samples).unwrap();
    let episode = replay(&s, &actions, None).unwrap();
    assert!(!episode.report.success_final);
    let a = abstraction(&s, &episode);
    assert_eq!(
        a.failure,
        Some(FailureKind::PlacementMisaligned),
        "{}",
        a.to_text()
    );
    let off = a.facts.offset_to_target.unwrap();
    assert!(
        (off[0] + 0.16).abs() < 0.02,
        "released about 16 cm short in x: {off:?}"
    );
    assert!(a.recoverability.recoverable, "{}", a.to_text());
    insta::assert_snapshot!("misplaced_abstraction", a.to_text());
    let program = builtin_program(&s, &a, &registry);
    insta::assert_snapshot!("misplaced_program", program);
    assert_repairs(&s, &episode, &program, &registry);
}
