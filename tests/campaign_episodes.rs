//! Closed-loop episodes: the scripted expert solves every example task through the same
//! 7-D delta actions a VLA gives, and a policy that does nothing fails the task.

use std::path::Path;

use vlamotor::campaign::episode::{
    Action, EpisodeOptions, Observation, Policy, PolicyOutput, run_episode,
};
use vlamotor::campaign::expert::ScriptedExpert;
use vlamotor::scene::{Scene, TaskSpec};

fn scene(path: &str) -> Scene {
    Scene::from_path(Path::new(path)).unwrap()
}

#[test]
fn the_expert_solves_every_example_task() {
    for path in [
        "examples/pick_up/cube.scene.json",
        "examples/put_on/coke_can_on_plate.scene.json",
        "examples/put_into/cube_into_basket.scene.json",
        "examples/move_to/sponge_near_bowl.scene.json",
    ] {
        let s = scene(path);
        let episode = run_episode(
            &s,
            &mut ScriptedExpert::default(),
            &EpisodeOptions::default(),
        )
        .unwrap();
        assert!(
            episode.report.success_final,
            "{path}: {:#?} after {} steps, {} IK failures",
            episode.report.predicates, episode.steps, episode.ik_failures
        );
        assert_eq!(episode.ik_failures, 0, "{path}");
        assert_eq!(episode.trace.actions.len(), episode.steps);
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
    fn act(&mut self, _observation: &Observation<'_>) -> Result<PolicyOutput, String> {
        Ok(PolicyOutput {
            action: Action::hold(1.0),
            latent: Some(vec![1.0, 0.0]),
        })
    }
}

#[test]
fn doing_nothing_fails_and_is_recorded() {
    let s = scene("examples/pick_up/cube.scene.json");
    let episode = run_episode(
        &s,
        &mut Idle,
        &EpisodeOptions {
            horizon: Some(12),
            ..EpisodeOptions::default()
        },
    )
    .unwrap();
    assert!(!episode.report.success_final && !episode.report.success_any);
    assert_eq!(episode.steps, 12);
    assert!(
        (episode.duration_s - 1.2).abs() < 1e-6,
        "{}",
        episode.duration_s
    );
    assert_eq!(episode.first_latent, Some(vec![1.0, 0.0]));
}
