//! The gripper's command side: where each finger's motor is told to go, decided each
//! physics step like the Franka Hand's force-limited grasp.
//!
//! The fingers are dynamic bodies on prismatic joints to the (kinematic) hand, each driven
//! by a position motor whose force is capped at the grip force (`sim::arm` builds them,
//! [`super::world`] steps them). This module only moves the motors' setpoints: toward the
//! commanded opening at the gripper's speed (half of it per finger), but never more than
//! [`LEAD`] ahead of where the finger actually is. With the motor's stiffness set so that
//! half of the lead already asks for the full force ([`motor_stiffness`]), a finger that is
//! blocked by an object is pushed at exactly the force cap, whatever the object's size or
//! stiffness, and a finger that is free follows its setpoint at the commanded speed. Both
//! motors share one setpoint, which couples the fingers like the Hand's mimic joint (see
//! [`Gripper::update`]).
//!
//! *Why force-capped motors and not kinematic pads servoed on the measured force:* a
//! kinematic pad's contact force depends on how far it presses into the object, and rapier
//! reads that penetration through soft contacts whose force beats with the pad's own
//! motion; on a sphere, touched on one point per pad, the servo held about 4 N instead of
//! 20 N, and the ball was squeezed out. A motor with a force cap is what a real parallel
//! gripper is: the solver balances the pad's contact force against the motor's capped push,
//! so the grip force is the set force on a cube, a can or a ball alike, and friction — μ of
//! pad times μ of object — decides whether the object holds.
//!
//! *Why the setpoint stays within [`LEAD`] of the finger:* with the setpoint at the command
//! (say fully closed) while an object holds the finger 3 cm away, a finger whose object
//! slips out would be flung shut by the full force; led by a few millimetres it closes on at
//! the gripper's speed, as the Franka Hand does.
//!
//! This is pure state, tested without physics.

use serde::{Deserialize, Serialize};

/// Default finger closing and opening speed (opening per second), the Franka Hand's 0.1 m/s.
pub const DEFAULT_SPEED: f64 = 0.1;

/// Default grip force per finger, newtons (the Franka Hand's usual grasp setting; its
/// continuous force is 70 N).
pub const DEFAULT_FORCE: f64 = 20.0;

/// Farthest a finger's motor setpoint runs ahead of the finger, metres along its joint.
pub const LEAD: f64 = 0.002;

/// Mass of one finger body, kilograms: the finger and its share of the drive's reflected
/// inertia. *Why not the bare finger's 15 g:* rapier makes a contact between two moving
/// bodies a spring scaled by their mass, and a 15 g finger pressing 20 N sank centimetres
/// into what it gripped; half a kilogram keeps the pads within a fraction of a millimetre of
/// the surface (with the world's stiffer contacts), and the joint carries it with the hand.
pub const FINGER_MASS: f64 = 0.5;

/// Stiffness of a finger's position motor for a grip force `force`, N/m: half of [`LEAD`]
/// asks for the whole force, so a blocked finger, led by the full lead, saturates at the cap.
/// A floor keeps free motion stiff for small forces.
pub fn motor_stiffness(force: f64) -> f64 {
    (2.0 * force / LEAD).max(5_000.0)
}

/// Damping of a finger's position motor for stiffness `stiffness`, N·s/m: light (the
/// stiffness times 0.1 ms). *Why light:* rapier's force-based motor reduces its error by
/// k/(h·k + c) per substep h (1/1920 s here); a critically damped c (200 N·s/m) outweighs
/// h·k (10 N·s/m) and left the motor pushing 3 N where it was asked for 20 N. The contact's
/// own damping and the solver keep the finger from ringing.
pub fn motor_damping(stiffness: f64) -> f64 {
    stiffness * 1.0e-4
}

/// The gripper's state.
///
/// Fields added after the first state files default when missing, so those files load: the
/// fingers then sit symmetrically at half the width each and the setpoints follow from the
/// command (see [`Gripper::setpoints`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Gripper {
    /// Current opening between the pads, metres (the sum of both fingers' positions).
    pub width: f64,
    /// Commanded opening, metres.
    pub target: f64,
    /// Opening at which both pads first touched during the current close, if they have.
    pub contact_width: Option<f64>,
    /// Grip force measured in the last step, newtons (the smaller of the two pads').
    #[serde(default)]
    pub force: f64,
    /// Each finger's position along its joint (left, right), metres; `None`: half the width.
    #[serde(default)]
    pub fingers: Option<[f64; 2]>,
    /// Each finger motor's position setpoint, metres; `None`: derived from the command.
    #[serde(default)]
    pub setpoints: Option<[f64; 2]>,
}

/// Limits of the gripper.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperLimits {
    /// Largest opening, metres.
    pub max_width: f64,
    /// Finger speed, opening per second.
    pub speed: f64,
    /// Most force each finger's motor pushes with, newtons.
    pub force: f64,
}

impl Gripper {
    /// A gripper at rest at `width`, commanded to stay there.
    pub fn at(width: f64) -> Gripper {
        Gripper {
            width,
            target: width,
            contact_width: None,
            force: 0.0,
            fingers: Some([width / 2.0; 2]),
            setpoints: Some([width / 2.0; 2]),
        }
    }

    /// Each finger's position, metres (half the width each when the state did not say).
    pub fn fingers(&self) -> [f64; 2] {
        self.fingers.unwrap_or([self.width / 2.0; 2])
    }

    /// Each finger motor's setpoint, metres. When the state did not say, half the width
    /// moved toward the command by at most [`LEAD`]: a restored grasp grips at once.
    pub fn setpoints(&self) -> [f64; 2] {
        self.setpoints.unwrap_or_else(|| {
            let half = self.width / 2.0;
            [(self.target / 2.0).clamp(half - LEAD, half + LEAD); 2]
        })
    }

    /// Put the fingers at `fingers` (measured after a physics step), recording the width, the
    /// grip force and whether both pads touch something.
    pub fn measured(&mut self, fingers: [f64; 2], both_touching: bool, force: f64) {
        self.fingers = Some(fingers);
        self.width = fingers[0] + fingers[1];
        self.force = if both_touching && force.is_finite() {
            force.max(0.0)
        } else {
            0.0
        };
        if self.target >= self.width {
            self.contact_width = None;
        } else if both_touching && self.contact_width.is_none() {
            self.contact_width = Some(self.width);
        }
    }

    /// Advance the motor setpoints by `dt` seconds; returns each motor's target velocity
    /// (metres per second along its joint) for the step.
    ///
    /// Both fingers get the same setpoint, half the opening's: the Franka Hand's fingers are
    /// coupled (one drive, a mimic joint), and so are these, within a millimetre. Two
    /// independent force-limited fingers pushing the same force would let the object and
    /// both fingers drift together along the closing axis whenever the hand accelerates
    /// sideways (a sponge moved 1 cm in the grasp); with a common setpoint a finger pushed
    /// a millimetre past its share pushes less, and the grasp is centred again.
    pub fn update(&mut self, dt: f64, limits: &GripperLimits) -> [f64; 2] {
        let step = limits.speed * dt;
        let goal = self.target.clamp(0.0, limits.max_width);
        let old = self.setpoints();
        let set = old[0] + old[1];
        let w = self.width;
        let set = if goal < set {
            (set - step).max(goal).max(w - 2.0 * LEAD).min(set)
        } else {
            (set + step).min(goal).min(w + 2.0 * LEAD).max(set)
        };
        let half = (0.5 * set).clamp(0.0, 0.5 * limits.max_width);
        self.setpoints = Some([half; 2]);
        old.map(|o| if dt > 0.0 { (half - o) / dt } else { 0.0 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const L: GripperLimits = GripperLimits {
        max_width: 0.08,
        speed: 0.1,
        force: 20.0,
    };

    const DT: f64 = 1.0 / 240.0;

    #[test]
    fn free_fingers_follow_the_command_at_the_gripper_speed() {
        let mut g = Gripper::at(0.08);
        g.target = 0.0;
        for _ in 0..24 {
            let v = g.update(DT, &L);
            assert!(v.iter().all(|v| (v + 0.05).abs() < 1e-9), "{v:?}");
            // The fingers follow exactly.
            let s = g.setpoints();
            g.measured(s, false, 0.0);
        }
        assert!((g.width - 0.07).abs() < 1e-9, "{}", g.width);
        for _ in 0..1000 {
            g.update(DT, &L);
            let s = g.setpoints();
            g.measured(s, false, 0.0);
        }
        assert_eq!(g.width, 0.0);
        assert_eq!(
            g.update(DT, &L),
            [0.0, 0.0],
            "at the command the setpoints rest"
        );
    }

    #[test]
    fn a_blocked_finger_is_led_by_the_lead_and_no_more() {
        let mut g = Gripper::at(0.08);
        g.target = 0.0;
        // An object 5 cm wide: the fingers stop at 2.5 cm each.
        for _ in 0..2000 {
            g.update(DT, &L);
            let s = g.setpoints().map(|s| s.max(0.025));
            g.measured(s, s[0] <= 0.025, 20.0);
        }
        let s = g.setpoints();
        assert!(
            s.iter().all(|s| (s - (0.025 - LEAD)).abs() < 1e-12),
            "{s:?}"
        );
        // The motor asks for at least the force cap there.
        assert!(motor_stiffness(L.force) * LEAD >= L.force);
        assert_eq!(g.contact_width, Some(0.05));
        assert_eq!(g.force, 20.0);
        // The object slips out, the fingers catch up with their setpoints, which then close
        // on at the gripper's speed: the lead never grows.
        let before = g.setpoints();
        g.measured(before, false, 0.0);
        assert_eq!(g.force, 0.0);
        let v = g.update(DT, &L);
        assert!(v.iter().all(|v| (v + 0.05).abs() < 1e-9), "{v:?}");
        assert!((before[0] - g.setpoints()[0] - 0.05 * DT).abs() < 1e-12);
    }

    #[test]
    fn opening_forgets_the_contact_and_respects_limits() {
        let mut g = Gripper {
            width: 0.05,
            target: 0.2,
            contact_width: Some(0.052),
            force: 0.0,
            fingers: Some([0.02, 0.03]),
            setpoints: None,
        };
        for _ in 0..1000 {
            g.update(DT, &L);
            let s = g.setpoints();
            g.measured(s, true, 0.0);
        }
        assert_eq!(g.width, 0.08);
        assert_eq!(g.contact_width, None);
        assert_eq!(g.fingers(), [0.04, 0.04]);
    }

    #[test]
    fn a_state_without_setpoints_grips_at_once() {
        // A state saved by the kinematic gripper: width and command only.
        let g = Gripper {
            width: 0.05,
            target: 0.0,
            contact_width: Some(0.052),
            force: 19.0,
            fingers: None,
            setpoints: None,
        };
        assert_eq!(g.fingers(), [0.025, 0.025]);
        assert_eq!(g.setpoints(), [0.025 - LEAD; 2]);
        let open = Gripper { target: 0.08, ..g };
        assert_eq!(open.setpoints(), [0.025 + LEAD; 2]);
    }
}
