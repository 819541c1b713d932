//! The gripper's opening, decided each physics step like a force-controlled parallel gripper.
//!
//! The fingers move symmetrically (the Franka Hand's mimic joint) toward the commanded
//! width at a bounded speed. When closing and both pads touch something, the width at that
//! moment is remembered and from then on the opening is servoed on the measured grip force
//! (the contact solver's normal impulse on the pads over the step): it closes while the
//! force is below the target and eases open above it, never past `max_squeeze` beyond first
//! contact (1–3 mm per pad) nor wider than first contact. So the pads grip with a real
//! force (20 N by default, the Franka Hand's usual setting), and friction — μ of pad times
//! μ of object — decides whether the object holds, as it does on the robot. If the pads lose
//! contact, the fingers close on gently to the deepest squeeze and, once they have stayed
//! there for [`LOSS_TIME`] with nothing between them (the object slipped out), on toward the
//! command. This is pure state, tested without physics.
//!
//! *Why the servo averages two steps and squeezes slowly:* the pads are kinematic, so the
//! force they measure depends on how fast they move into the object as much as on how deep
//! they are. On a heavy object a 50 µm step inward reads 35 N more, the next step outward
//! 35 N less; a servo acting on each step alone beat 6 N / 38 N forever, and the object crept
//! out during the weak steps. The mean of two steps cancels that beat, and a squeeze speed of
//! a few millimetres per second keeps the kicks small. *Why contact is not forgotten at
//! once:* a cylinder nudged by the first touch leaves one pad for a step or two; closing on at
//! full speed then drove the pads a millimetre into it and remembered that as the surface.
//! *Why contact is not forgotten at the deepest squeeze either, for a while:* a soft object
//! squeezed as deep as allowed can leave a pad for a single step; forgetting it then let the
//! fingers close on and record a new, deeper "first contact" on the next touch, 4 mm more
//! squeeze per dropout. The first contact of a close command stays the reference until the
//! pads have been at the deepest squeeze with nothing between them for [`LOSS_TIME`].

use serde::{Deserialize, Serialize};

/// Default finger closing and opening speed (opening per second), the Franka Hand's 0.1 m/s.
pub const DEFAULT_SPEED: f64 = 0.1;

/// Default grip force, newtons.
pub const DEFAULT_FORCE: f64 = 20.0;

/// Default deepest squeeze past first contact, metres of opening (2 mm per pad).
pub const DEFAULT_MAX_SQUEEZE: f64 = 0.004;

/// Opening change per newton of force error per step, m/N (capped at [`SQUEEZE_SPEED`]):
/// slow enough to stay stable on the stiffest contacts (a few 10⁴ N/m of opening), fast
/// enough to reach 20 N in a few tenths of a second.
const COMPLIANCE: f64 = 4.0e-6;

/// Fastest the fingers squeeze or ease off while in contact, opening per second.
const SQUEEZE_SPEED: f64 = 0.005;

/// Relative force error the servo accepts without moving the fingers.
const FORCE_TOLERANCE: f64 = 0.15;

/// Seconds the pads must stay at the deepest squeeze with nothing between them before the
/// object counts as gone and the fingers close on toward the command (12 steps at 240 Hz:
/// far longer than a contact's one- or two-step dropout, short next to a slip's fall).
pub const LOSS_TIME: f64 = 0.05;

/// The gripper's state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gripper {
    /// Current opening between the pads, metres.
    pub width: f64,
    /// Commanded opening, metres.
    pub target: f64,
    /// Opening at which both pads first touched during the current close, if they have.
    pub contact_width: Option<f64>,
    /// Grip force measured in the previous step, newtons (the servo acts on the mean of two).
    #[serde(default)]
    pub force: f64,
    /// Seconds the pads have been at the deepest squeeze of the current contact with nothing
    /// between them (see [`LOSS_TIME`]). Defaults to 0 so that states saved before it load.
    #[serde(default)]
    pub lost_for: f64,
}

/// Limits and gains of the gripper.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperLimits {
    /// Largest opening, metres.
    pub max_width: f64,
    /// Finger speed, opening per second.
    pub speed: f64,
    /// Grip force to hold once both pads touch, newtons.
    pub force: f64,
    /// Deepest squeeze past first contact, metres of opening.
    pub max_squeeze: f64,
}

impl Gripper {
    /// A gripper at rest at `width`, commanded to stay there.
    pub fn at(width: f64) -> Gripper {
        Gripper {
            width,
            target: width,
            contact_width: None,
            force: 0.0,
            lost_for: 0.0,
        }
    }

    /// Advance by `dt` seconds given whether both pads touch something now and the grip
    /// force they feel (newtons, the smaller of the two); returns the new opening.
    pub fn update(
        &mut self,
        dt: f64,
        both_touching: bool,
        force: f64,
        limits: &GripperLimits,
    ) -> f64 {
        let step = limits.speed * dt;
        let squeeze = SQUEEZE_SPEED * dt;
        let valid = |f: f64| if f.is_finite() { f.max(0.0) } else { 0.0 };
        let force = valid(force);
        let mean = 0.5 * (force + valid(self.force));
        self.force = if both_touching { force } else { 0.0 };
        if both_touching {
            self.lost_for = 0.0;
        }
        if self.target >= self.width {
            self.contact_width = None;
            self.lost_for = 0.0;
            self.width = (self.width + step).min(self.target);
        } else if let Some(first) = self.contact_width.or(both_touching.then_some(self.width)) {
            self.contact_width = Some(first);
            let deepest = self.target.max(first - limits.max_squeeze).min(first);
            if both_touching {
                let error = limits.force - mean;
                let close = if error.abs() <= FORCE_TOLERANCE * limits.force {
                    0.0
                } else {
                    (error * COMPLIANCE).clamp(-squeeze, squeeze)
                };
                self.width = (self.width - close).clamp(deepest, first);
            } else if self.width > deepest {
                // Contact lost for a moment, or the object is leaving: close on gently.
                self.width = (self.width - squeeze).max(deepest);
            } else {
                // As deep as allowed with nothing between the pads: a dropout of a step or two
                // keeps the first contact as the reference (forgetting it here let every
                // dropout add a full squeeze); nothing there for LOSS_TIME means it is gone.
                self.lost_for += dt;
                if self.lost_for + 1e-9 >= LOSS_TIME {
                    self.contact_width = None;
                    self.lost_for = 0.0;
                    self.width = (self.width - step).max(self.target);
                }
                // Otherwise hold still: a dropout is no reason to move.
            }
        } else {
            self.width = (self.width - step).max(self.target);
        }
        self.width = self.width.clamp(0.0, limits.max_width);
        self.width
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const L: GripperLimits = GripperLimits {
        max_width: 0.08,
        speed: 0.1,
        force: 20.0,
        max_squeeze: 0.004,
    };

    #[test]
    fn closes_at_bounded_speed_and_stops_past_contact() {
        let mut g = Gripper::at(0.08);
        g.target = 0.0;
        let dt = 1.0 / 240.0;
        let mut w = g.width;
        // Free closing: 0.1 m/s.
        for _ in 0..24 {
            w = g.update(dt, false, 0.0, &L);
        }
        assert!((w - 0.07).abs() < 1e-9, "{w}");
        // Both pads touch at 0.07 on a contact of 20 kN/m per metre of opening: the
        // fingers servo to 20 N (1 mm of squeeze) within the servo's tolerance, and hold.
        for _ in 0..200 {
            let force = (0.07 - w) * 20_000.0;
            w = g.update(dt, true, force, &L);
        }
        assert!((w - 0.069).abs() <= FORCE_TOLERANCE * 0.001 + 1e-9, "{w}");
        let held = w;
        for _ in 0..50 {
            let force = (0.07 - w) * 20_000.0;
            w = g.update(dt, true, force, &L);
        }
        assert_eq!(w, held, "within the tolerance the fingers stay still");
        assert!(g.contact_width.is_some_and(|c| (c - 0.07).abs() < 1e-9));
        // A soft object never reaches 20 N: the squeeze stops at 4 mm.
        for _ in 0..200 {
            w = g.update(dt, true, 0.0, &L);
        }
        assert!((w - 0.066).abs() < 1e-9, "{w}");
        // Too much force eases the fingers open, but never wider than first contact.
        for _ in 0..200 {
            w = g.update(dt, true, 1e6, &L);
        }
        assert!((w - 0.07).abs() < 1e-9, "{w}");
        // Contact lost: the fingers close on gently, in case it was a moment's bounce…
        let before = w;
        w = g.update(dt, false, 0.0, &L);
        assert!((before - w - 0.005 * dt).abs() < 1e-12 && g.contact_width.is_some());
        // … down to the deepest squeeze, where they wait LOSS_TIME for it to come back…
        let mut gentle = 1;
        while w > 0.066 + 1e-12 {
            w = g.update(dt, false, 0.0, &L);
            gentle += 1;
            assert!(gentle < 250, "{w}");
        }
        let mut held = 0;
        while g.contact_width.is_some() {
            w = g.update(dt, false, 0.0, &L);
            if (w - 0.066).abs() < 1e-9 {
                held += 1;
            }
            assert!(held < 30, "{w}");
        }
        // The last gentle step may land a rounding error above the limit, hence the range.
        let waiting = (LOSS_TIME / dt).round() as usize;
        assert!((waiting - 1..=waiting).contains(&held), "{held} steps");
        // … and then, with nothing between them, on at full speed again.
        assert!((w - (0.066 - 0.1 * dt)).abs() < 1e-9, "{w}");
    }

    /// A soft object `width` wide between the pads: the force grows with the penetration
    /// past its surface, too softly to reach 20 N within the squeeze limit.
    fn soft_contact(w: f64, width: f64) -> (bool, f64) {
        let depth = width - w;
        (depth >= 0.0, depth.max(0.0) * 2_000.0)
    }

    #[test]
    fn single_step_dropouts_never_squeeze_past_the_limit_from_first_contact() {
        // One step without contact per second, at the deepest squeeze: each used to forget
        // the contact and record a new, deeper "first contact" on the next touch (4 mm more
        // squeeze per dropout, 17 mm after a few seconds).
        let dt = 1.0 / 240.0;
        let object = 0.05;
        let mut g = Gripper::at(0.08);
        g.target = 0.0;
        let mut first = None;
        let mut deepest = f64::INFINITY;
        for k in 0..(240 * 10) {
            let (touching, force) = soft_contact(g.width, object);
            let dropout = k % 240 == 239;
            let (touching, force) = if dropout {
                (false, 0.0)
            } else {
                (touching, force)
            };
            let w = g.update(dt, touching, force, &L);
            if first.is_none() {
                first = g.contact_width;
            }
            if first.is_some() {
                deepest = deepest.min(w);
                assert_eq!(g.contact_width, first, "step {k}: the reference moved");
            }
        }
        let first = first.expect("the pads touched");
        assert!(first <= object + 1e-12 && first > object - 0.1 * dt - 1e-12);
        assert!(
            deepest >= first - L.max_squeeze - 1e-12,
            "squeezed {:.1} mm past first contact",
            (first - deepest) * 1e3
        );
        // The soft object never reaches 20 N: the squeeze sits at the limit.
        assert!(
            (deepest - (first - L.max_squeeze)).abs() < 1e-9,
            "{deepest}"
        );
    }

    #[test]
    fn an_object_that_leaves_the_hand_lets_the_fingers_close() {
        let dt = 1.0 / 240.0;
        let mut g = Gripper::at(0.08);
        g.target = 0.0;
        for _ in 0..480 {
            let (touching, force) = soft_contact(g.width, 0.05);
            g.update(dt, touching, force, &L);
        }
        let squeezed = g.width;
        assert!(g.contact_width.is_some() && squeezed < 0.05);
        // It slips out: nothing between the pads from now on. After LOSS_TIME at the limit
        // the fingers close on to the command at full speed.
        let mut t = 0.0;
        while g.width > 0.0 {
            g.update(dt, false, 0.0, &L);
            t += dt;
            assert!(t < LOSS_TIME + squeezed / L.speed + 2.0 * dt, "{}", g.width);
        }
        assert_eq!(g.contact_width, None);
    }

    #[test]
    fn a_force_that_beats_from_step_to_step_does_not_drive_the_servo() {
        // A stiff contact that reads high on every squeeze and low on every release: the
        // two-step mean sees the steady 20 N and the fingers hold still.
        let mut g = Gripper::at(0.07);
        g.target = 0.0;
        g.contact_width = Some(0.07);
        g.width = 0.0695;
        let dt = 1.0 / 240.0;
        for k in 0..100 {
            let force = if k % 2 == 0 { 35.0 } else { 5.0 };
            g.update(dt, true, force, &L);
        }
        assert!((g.width - 0.0695).abs() < 1e-4, "{}", g.width);
    }

    #[test]
    fn opening_forgets_the_contact_and_respects_limits() {
        let mut g = Gripper {
            width: 0.05,
            target: 0.2,
            contact_width: Some(0.052),
            force: 0.0,
            lost_for: 0.01,
        };
        for _ in 0..1000 {
            g.update(1.0 / 240.0, true, 0.0, &L);
        }
        assert_eq!(g.width, 0.08);
        assert_eq!(g.contact_width, None);
        assert_eq!(g.lost_for, 0.0);
    }

    #[test]
    fn a_command_wider_than_the_contact_stops_at_the_command() {
        let mut g = Gripper::at(0.08);
        g.target = 0.069;
        for _ in 0..200 {
            g.update(1.0 / 240.0, g.width <= 0.07, 0.0, &L);
        }
        assert!((g.width - 0.069).abs() < 1e-12);
    }
}
