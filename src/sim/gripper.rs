//! The gripper's opening, decided each physics step like a force-controlled parallel gripper.
//!
//! The fingers move symmetrically (the Franka Hand's mimic joint) toward the commanded
//! width at a bounded speed. When closing and both pads touch something, the width at that
//! moment is remembered and from then on the opening is servoed on the measured grip force
//! (the contact solver's normal impulse on the pads over the step): it closes while the
//! force is below the target and eases open above it, never past `max_squeeze` beyond first
//! contact (1–3 mm per pad) nor wider than first contact. So the pads grip with a real
//! force (20 N by default, the Franka Hand's usual setting), and friction — μ of pad times
//! μ of object — decides whether the object holds, as it does on the robot. If the object
//! slips out (the pads lose contact), the fingers close on toward the command. This is pure
//! state, tested without physics.

use serde::{Deserialize, Serialize};

/// Default finger closing and opening speed (opening per second), the Franka Hand's 0.1 m/s.
pub const DEFAULT_SPEED: f64 = 0.1;

/// Default grip force, newtons.
pub const DEFAULT_FORCE: f64 = 20.0;

/// Default deepest squeeze past first contact, metres of opening (2 mm per pad).
pub const DEFAULT_MAX_SQUEEZE: f64 = 0.004;

/// Opening change per newton of force error per step, m/N: slow enough to stay stable on
/// the stiffest contacts (a few 10⁴ N/m of opening), fast enough to reach 20 N in ~0.1 s.
const COMPLIANCE: f64 = 4.0e-6;

/// The gripper's state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gripper {
    /// Current opening between the pads, metres.
    pub width: f64,
    /// Commanded opening, metres.
    pub target: f64,
    /// Opening at which both pads first touched during the current close, if they have.
    pub contact_width: Option<f64>,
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
        if self.target >= self.width {
            self.contact_width = None;
            self.width = (self.width + step).min(self.target);
        } else if both_touching {
            let first = *self.contact_width.get_or_insert(self.width);
            let deepest = self.target.max(first - limits.max_squeeze);
            let force = if force.is_finite() { force } else { 0.0 };
            let close = ((limits.force - force) * COMPLIANCE).clamp(-step, step);
            self.width = (self.width - close).clamp(deepest.min(first), first);
        } else {
            self.contact_width = None;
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
        // fingers servo to 20 N (1 mm of squeeze) and hold.
        for _ in 0..200 {
            let force = (0.07 - w) * 20_000.0;
            w = g.update(dt, true, force, &L);
        }
        assert!((w - 0.069).abs() < 1e-6, "{w}");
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
        // The object slips out: closing resumes toward the command.
        let before = w;
        w = g.update(dt, false, 0.0, &L);
        assert!(w < before && g.contact_width.is_none());
    }

    #[test]
    fn opening_forgets_the_contact_and_respects_limits() {
        let mut g = Gripper {
            width: 0.05,
            target: 0.2,
            contact_width: Some(0.052),
        };
        for _ in 0..1000 {
            g.update(1.0 / 240.0, true, 0.0, &L);
        }
        assert_eq!(g.width, 0.08);
        assert_eq!(g.contact_width, None);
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
