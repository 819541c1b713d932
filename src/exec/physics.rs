//! The physics backend: grounded motions executed in the rapier world of [`crate::sim`].
//!
//! Trajectories are sampled at the physics rate and fed to the kinematic arm; the gripper
//! is force-limited. While something is held, the backend watches the object against the
//! hand: a drift of more than [`SLIP_TOLERANCE`] is `grasp-slipped`, losing the fingers'
//! contact is `object-dropped`. A non-finger link touching an object is a `collision`. The
//! task checker is fed a snapshot every [`CHECK_PERIOD`] seconds of simulated time.

use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector3};

use super::backend::{Backend, RuntimeIssue};
use super::belief::ObjectBelief;
use super::feedback::ErrorKind;
use crate::motion::Trajectory;
use crate::robot::{JointConfig, Pose};
use crate::sim::World;
use crate::sim::tasks::{Checker, TaskReport};

/// How far a held object may move against the hand before it counts as slipping (in rapier,
/// cylinders slip 3–10 mm during a lift).
pub const SLIP_TOLERANCE: f64 = 0.01;

/// Seconds of simulated time between two task-checker updates.
pub const CHECK_PERIOD: f64 = 0.1;

/// Seconds the fingers get to close or open: 0.4 s from fully open to a 4 cm object at
/// 0.1 m/s, then up to 0.8 s for the servo's 4 mm of squeeze at 5 mm/s.
const GRIPPER_TIME: f64 = 1.2;

/// One recorded sample of the world, for recordings.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Sample {
    /// Simulated time.
    pub time: f64,
    /// Arm joints.
    pub joints: Vec<f64>,
    /// Gripper opening.
    pub gripper: f64,
    /// The opening the gripper is commanded to (0 while closing on an object).
    pub gripper_command: f64,
    /// End-effector pose.
    pub ee_position: [f64; 3],
    /// End-effector orientation [x, y, z, w].
    pub ee_quaternion: [f64; 4],
    /// Object poses: id, position, quaternion [x, y, z, w].
    pub objects: Vec<(String, [f64; 3], [f64; 4])>,
}

/// Moments on a fixed grid `origin + k · period` of simulated time.
///
/// *Why a grid and not "the last moment plus a period":* the physics clock only ticks in
/// whole steps, so a period that does not divide the step rate is always overshot a little;
/// restarting from the overshoot added it to every interval (45 Hz came out as 40 Hz, 7 Hz as
/// 6.86 Hz). On a grid each moment is the first step at or after its grid time, and the rate
/// is exact on average.
#[derive(Debug, Clone, Copy)]
struct Grid {
    origin: f64,
    period: f64,
    /// Index of the next grid time still to come.
    next: u64,
}

impl Grid {
    /// A grid whose first moment is `origin`.
    fn starting(origin: f64, period: f64) -> Grid {
        Grid {
            origin,
            period,
            next: 0,
        }
    }

    /// Whether `t` has reached the next grid time. If so, the grid moves on to the first grid
    /// time after `t`: points missed by a long step are skipped, not caught up in a burst. A
    /// period that is not positive is due on every call.
    fn due(&mut self, t: f64) -> bool {
        // The clock is `start + steps · dt` in floating point: allow for its rounding.
        const EPS: f64 = 1e-9;
        // NaN as well as zero and negative periods: due every time.
        if self.period.is_nan() || self.period <= 0.0 {
            return true;
        }
        let at = self.origin + self.next as f64 * self.period;
        if t + EPS < at {
            return false;
        }
        // Grid points at or before `t`; the cast saturates (an infinite period gives 0).
        let passed = ((t + EPS - self.origin) / self.period).floor().max(0.0) as u64;
        self.next = passed.saturating_add(1).max(self.next.saturating_add(1));
        true
    }
}

/// Runs grounded programs in rapier.
pub struct PhysicsBackend {
    world: World,
    checker: Option<Checker>,
    check_grid: Grid,
    held: Option<(String, Pose)>,
    /// Every object the hand has held during the run (assumed at the start or grasped), so
    /// that the verdict can tell a misplaced object from one that was never picked up.
    ever_held: Vec<String>,
    record_grid: Option<Grid>,
    /// Whether the backend has stepped the world yet.
    stepped: bool,
    /// Arm contacts (link, other) the world already had when the backend took it over: a
    /// world restored from a state learns of them only at its first step, as contacts that
    /// start then. The program did not cause them, so they are no collision until they end.
    preexisting: Vec<(String, String)>,
    /// Samples recorded so far (when recording).
    pub samples: Vec<Sample>,
}

impl PhysicsBackend {
    /// Wrap a world; `checker` judges the task as the run goes; `record_period` keeps a sample
    /// every so many seconds, on a fixed grid from the world's time now (each sample is the
    /// first physics step at or after its grid time; a period that is not positive keeps
    /// every step).
    pub fn new(
        world: World,
        checker: Option<Checker>,
        record_period: Option<f64>,
    ) -> PhysicsBackend {
        let t = world.time();
        let mut b = PhysicsBackend {
            world,
            checker,
            check_grid: Grid::starting(t, CHECK_PERIOD),
            held: None,
            ever_held: Vec::new(),
            record_grid: record_period.map(|p| Grid::starting(t, p)),
            stepped: false,
            preexisting: Vec::new(),
            samples: Vec::new(),
        };
        b.observe();
        b
    }

    /// The world, for final queries.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Take object `id` as held from now on, as if the hand had just grasped it (a run
    /// that continues an episode which ended with the object between the pads). The caller
    /// vouches for the grip: a world restored from a state has no contacts until it steps.
    /// `false`, and nothing changes, when there is no such object.
    pub fn assume_held(&mut self, id: &str) -> bool {
        let tcp = self.world.ee_pose();
        match self.object_pose(id) {
            Some(pose) => {
                self.held = Some((id.to_string(), tcp.inv_mul(&pose)));
                self.note_held(id);
                true
            }
            None => false,
        }
    }

    /// Whether the hand holds object `id` now: a grasp of it succeeded (or the run started
    /// with it in hand), nothing since lost it (slip, drop, release), and both fingers
    /// still touch it. Fingers that touch an object they never grasped, jammed against it
    /// after a missed grasp, do not hold it.
    pub fn holds(&self, id: &str) -> bool {
        self.held.as_ref().is_some_and(|(h, _)| h == id) && self.world.grasped(id)
    }

    /// Whether the hand held object `id` at some point of the run.
    pub fn ever_held(&self, id: &str) -> bool {
        self.ever_held.iter().any(|h| h == id)
    }

    fn note_held(&mut self, id: &str) {
        if !self.ever_held(id) {
            self.ever_held.push(id.to_string());
        }
    }

    /// The checker's verdict so far.
    pub fn report(&self) -> Option<&TaskReport> {
        self.checker.as_ref().map(Checker::report)
    }

    fn object_pose(&self, id: &str) -> Option<Pose> {
        self.world.object(id).map(|o| {
            let q = UnitQuaternion::from_quaternion(Quaternion::new(
                o.rotation[3],
                o.rotation[0],
                o.rotation[1],
                o.rotation[2],
            ));
            Pose::from_parts(
                Translation3::new(o.position[0], o.position[1], o.position[2]),
                q,
            )
        })
    }

    /// Checker and recording on their periods.
    fn observe(&mut self) {
        let t = self.world.time();
        if self.check_grid.due(t)
            && let Some(c) = &mut self.checker
        {
            c.update(&self.world.task_snapshot());
        }
        if let Some(grid) = &mut self.record_grid
            && grid.due(t)
        {
            let ee = self.world.ee_pose();
            let q = ee.rotation.into_inner().coords;
            self.samples.push(Sample {
                time: t,
                joints: self.world.arm_joints().to_vec(),
                gripper: self.world.gripper_width(),
                gripper_command: self.world.gripper().target,
                ee_position: [ee.translation.x, ee.translation.y, ee.translation.z],
                ee_quaternion: [q.x, q.y, q.z, q.w],
                objects: self
                    .world
                    .objects()
                    .into_iter()
                    .map(|o| (o.id, o.position, o.rotation))
                    .collect(),
            });
        }
    }

    fn step(&mut self) -> Result<(), RuntimeIssue> {
        self.world.step();
        self.observe();
        self.watch()
    }

    /// Runtime checks after a step: the held object still in hand, no link but the fingers on an object.
    fn watch(&mut self) -> Result<(), RuntimeIssue> {
        let first = !self.stepped;
        self.stepped = true;
        for event in self.world.take_events() {
            let pair = (event.contact.link.clone(), event.contact.other.clone());
            if first && event.started {
                self.preexisting.push(pair);
                continue;
            }
            if let Some(i) = self.preexisting.iter().position(|p| *p == pair) {
                if !event.started {
                    self.preexisting.swap_remove(i);
                }
                continue;
            }
            if event.started
                && !event.contact.finger
                && event.contact.other != "table"
                && self
                    .held
                    .as_ref()
                    .is_none_or(|(h, _)| *h != event.contact.other)
            {
                return Err(RuntimeIssue {
                    kind: ErrorKind::Collision,
                    message: format!(
                        "{} hit `{}` at t = {:.2} s",
                        event.contact.link, event.contact.other, event.time
                    ),
                });
            }
        }
        if let Some((id, object_in_tcp)) = self.held.clone() {
            let tcp = self.world.ee_pose();
            let Some(actual) = self.object_pose(&id) else {
                return Ok(());
            };
            let expected = tcp * object_in_tcp;
            let drift = (actual.translation.vector - expected.translation.vector).norm();
            if !self.world.grasped(&id) && drift > 3.0 * SLIP_TOLERANCE {
                self.held = None;
                return Err(RuntimeIssue {
                    kind: ErrorKind::ObjectDropped,
                    message: format!(
                        "`{id}` fell out of the gripper ({:.1} cm from where the hand carried it)",
                        drift * 100.0
                    ),
                });
            }
            if drift > SLIP_TOLERANCE {
                self.held = None;
                return Err(RuntimeIssue {
                    kind: ErrorKind::GraspSlipped,
                    message: format!("`{id}` slipped {:.1} cm in the grasp", drift * 100.0),
                });
            }
        }
        Ok(())
    }

    fn run(&mut self, seconds: f64) -> Result<(), RuntimeIssue> {
        let steps = (seconds.max(0.0) / self.world.dt()).ceil() as usize;
        for _ in 0..steps {
            self.step()?;
        }
        Ok(())
    }

    fn gripper_to(&mut self, width: f64) {
        let _ = self.world.set_gripper(width);
        // Close or open until the fingers stop (contact or target), within a time limit.
        let mut last = self.world.gripper_width();
        let mut still = 0;
        let steps = (GRIPPER_TIME / self.world.dt()).ceil() as usize;
        for _ in 0..steps {
            if self.step().is_err() {
                break;
            }
            let w = self.world.gripper_width();
            still = if (w - last).abs() < 1e-5 {
                still + 1
            } else {
                0
            };
            last = w;
            if still > 12 {
                break;
            }
        }
    }
}

impl Backend for PhysicsBackend {
    fn joints(&self) -> JointConfig {
        JointConfig::from_row_slice(self.world.arm_joints())
    }

    fn gripper_width(&self) -> f64 {
        self.world.gripper_width()
    }

    fn follow(&mut self, trajectory: &Trajectory) -> Result<(), RuntimeIssue> {
        let dt = self.world.dt();
        let steps = (trajectory.duration() / dt).ceil() as usize;
        for i in 1..=steps {
            let q = trajectory
                .sample((i as f64 * dt).min(trajectory.duration()))
                .q;
            self.world
                .set_arm_target(q.as_slice())
                .map_err(|e| RuntimeIssue {
                    kind: ErrorKind::InvalidState,
                    message: e.to_string(),
                })?;
            self.step()?;
        }
        Ok(())
    }

    fn set_gripper(&mut self, width: f64) {
        self.gripper_to(width);
    }

    fn close_gripper(&mut self) -> f64 {
        self.gripper_to(0.0);
        self.world.gripper_width()
    }

    fn grasp(&mut self, object: &ObjectBelief) -> Result<(), RuntimeIssue> {
        let before = self.world.gripper_width();
        let width = super::geometry::grasp_width(object, super::belief::Approach::Top);
        let regrasp = self.held.as_ref().is_some_and(|(id, _)| *id == object.id);
        if before + 1e-3 < width && !regrasp {
            // The fingers cannot have gone around it: they came down on top of it. They may
            // still end up touching it on both sides (jammed into a tipped can), which is
            // not holding it: `holds` asks for a grasp that succeeded.
            self.gripper_to(0.0);
            return Err(RuntimeIssue {
                kind: ErrorKind::GraspMissed,
                message: format!(
                    "the gripper was open {:.1} cm but `{}` is {:.1} cm wide: the fingers landed on it",
                    before * 100.0,
                    object.id,
                    width * 100.0
                ),
            });
        }
        self.gripper_to(0.0);
        if !self.world.grasped(&object.id) {
            let (left, right) = self.world.fingers_touching(&object.id);
            let why = match (left, right) {
                (false, false) if self.world.gripper_width() < 0.005 => {
                    "the fingers closed on nothing".to_string()
                }
                (false, false) => "the fingers closed on something else".to_string(),
                _ => "only one finger touches it".to_string(),
            };
            let width = super::geometry::grasp_width(object, super::belief::Approach::Top);
            let hint = if before + 1e-3 < width {
                format!(
                    "; the gripper was open {:.1} cm for an object {:.1} cm wide",
                    before * 100.0,
                    width * 100.0
                )
            } else {
                String::new()
            };
            return Err(RuntimeIssue {
                kind: ErrorKind::GraspMissed,
                message: format!("grasping `{}` failed: {why}{hint}", object.id),
            });
        }
        // A re-grasp of what the hand already holds keeps the reference from the first
        // grasp, so slip that builds up over several steps is still caught.
        if !regrasp {
            let tcp = self.world.ee_pose();
            if let Some(pose) = self.object_pose(&object.id) {
                self.held = Some((object.id.clone(), tcp.inv_mul(&pose)));
            }
        }
        self.note_held(&object.id);
        Ok(())
    }

    fn open_gripper(&mut self) {
        self.held = None;
        self.gripper_to(crate::exec::geometry::MAX_OPENING);
        let _ = self.run(0.3);
    }

    fn wait(&mut self, seconds: f64) {
        let _ = self.run(seconds);
    }

    fn locate(&mut self, id: &str) -> Option<(Vector3<f64>, f64)> {
        self.world
            .object(id)
            .map(|o| (Vector3::from(o.position), o.yaw))
    }

    fn time(&self) -> f64 {
        self.world.time()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::Robot;
    use crate::scene::Scene;
    use crate::sim::WorldOptions;

    fn backend(record_period: f64) -> PhysicsBackend {
        let world = World::new(
            &Scene::with_objects(Vec::new()),
            &Robot::panda(),
            WorldOptions::default(),
        )
        .expect("an empty scene builds");
        PhysicsBackend::new(world, None, Some(record_period))
    }

    #[test]
    fn recordings_keep_rates_that_do_not_divide_the_step_rate() {
        // 7 Hz and 45 Hz do not divide 240 Hz: restarting the period from each (late) sample
        // gave 6.86 Hz and 40 Hz.
        for rate in [7.0, 45.0, 30.0] {
            let mut b = backend(1.0 / rate);
            let dt = b.world().dt();
            let seconds = 3.0;
            b.wait(seconds);
            let expected = (rate * seconds) as usize + 1;
            assert_eq!(b.samples.len(), expected, "{rate} Hz");
            for (k, s) in b.samples.iter().enumerate() {
                let grid = k as f64 / rate;
                assert!(
                    s.time + 1e-9 >= grid && s.time < grid + dt,
                    "{rate} Hz: sample {k} at {} for grid time {grid}",
                    s.time
                );
            }
        }
    }

    #[test]
    fn a_late_clock_skips_grid_points_instead_of_bursting() {
        let mut g = Grid::starting(1.0, 0.1);
        assert!(g.due(1.0));
        assert!(!g.due(1.05));
        // Jumped past 1.1, 1.2 and 1.3: one moment now, the next at 1.4.
        assert!(g.due(1.35));
        assert!(!g.due(1.36));
        assert!(!g.due(1.4 - 1e-6));
        assert!(g.due(1.4));
        assert!(!g.due(1.4));
        // Step-clock rounding still lands on the grid point.
        assert!(g.due(1.5 - 1e-12));
        // Not positive: every call.
        let mut every = Grid::starting(0.0, 0.0);
        assert!(every.due(0.0) && every.due(0.0));
        let mut once = Grid::starting(0.0, f64::INFINITY);
        assert!(once.due(0.0) && !once.due(1e9));
    }
}
