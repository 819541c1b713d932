//! What touches what after a physics step: finger pads on objects, objects on their supports,
//! and the arm on anything (the collision events the interpreter reports).
//!
//! Every collider carries its [`Role`] in rapier's `user_data`, so one pass over the narrow
//! phase's contact pairs classifies everything; no hash maps, so the result is the same on
//! every run.

use std::collections::BTreeSet;

use rapier3d::prelude::PhysicsWorld;

/// Two surfaces closer than this (metres) touch. Rapier keeps speculative contacts a few
/// millimetres ahead; only these near ones count.
pub const TOUCH_DISTANCE: f32 = 0.0005;

/// What a collider stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Role {
    /// The table slab.
    Table,
    /// Scene object `i` (index into the world's objects).
    Object(usize),
    /// Arm link `i` (index into the arm's links), not a pad.
    Link(usize),
    /// The pad of finger `f` (0 left, 1 right).
    Pad(usize),
}

impl Role {
    /// As rapier user data: a tag in the high bits, the index in the low 64.
    pub fn encode(self) -> u128 {
        let (tag, i) = match self {
            Role::Table => (1u128, 0usize),
            Role::Object(i) => (2, i),
            Role::Link(i) => (3, i),
            Role::Pad(f) => (4, f),
        };
        (tag << 64) | i as u128
    }

    /// Back from rapier user data; `None` for colliders we did not tag.
    pub fn decode(data: u128) -> Option<Role> {
        let i = (data & u64::MAX as u128) as usize;
        match data >> 64 {
            1 => Some(Role::Table),
            2 => Some(Role::Object(i)),
            3 => Some(Role::Link(i)),
            4 => Some(Role::Pad(i)),
            _ => None,
        }
    }
}

/// What the arm touched: an object or the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Touched {
    /// Scene object `i`.
    Object(usize),
    /// The table.
    Table,
}

/// The contact summary of one step.
#[derive(Debug, Clone, Default)]
pub(crate) struct Contacts {
    /// Objects each pad touches (left, right).
    pub pads: [BTreeSet<usize>; 2],
    /// Normal impulse each pad received from objects during the step, N·s.
    pub pad_impulse: [f64; 2],
    /// Objects resting on the table or on another object.
    pub supported: BTreeSet<usize>,
    /// Objects touched by any part of the robot (pads included).
    pub robot: BTreeSet<usize>,
    /// (arm link index, what) for every non-pad link contact; pads appear with the link
    /// index of their finger.
    pub arm: BTreeSet<(usize, Touched)>,
}

impl Contacts {
    /// Classify the narrow phase of `phys`. `pad_links` maps each pad to its finger's link
    /// index; `base_links` (standing on the table) never count as touching the table.
    pub fn gather(
        phys: &PhysicsWorld,
        pad_links: [Option<usize>; 2],
        base_links: &[usize],
    ) -> Contacts {
        let mut out = Contacts::default();
        for pair in phys.narrow_phase.contact_pairs() {
            let closest = pair
                .manifolds()
                .iter()
                .flat_map(|m| m.points.iter().map(|p| p.dist))
                .fold(f32::INFINITY, f32::min);
            if closest > TOUCH_DISTANCE {
                continue;
            }
            let role = |h| {
                phys.colliders
                    .get(h)
                    .and_then(|c: &rapier3d::prelude::Collider| Role::decode(c.user_data))
            };
            let (Some(a), Some(b)) = (role(pair.collider1), role(pair.collider2)) else {
                continue;
            };
            for (x, y) in [(a, b), (b, a)] {
                if let (Role::Pad(f), Role::Object(_)) = (x, y)
                    && let Some(slot) = out.pad_impulse.get_mut(f)
                {
                    *slot += pair.total_impulse_magnitude() as f64;
                }
            }
            out.add(a, b, pad_links, base_links);
            out.add(b, a, pad_links, base_links);
        }
        out
    }

    /// Record that `a` touches `b` (called for both orders).
    fn add(&mut self, a: Role, b: Role, pad_links: [Option<usize>; 2], base_links: &[usize]) {
        match (a, b) {
            (Role::Object(i), Role::Table) | (Role::Object(i), Role::Object(_)) => {
                self.supported.insert(i);
            }
            (Role::Pad(f), Role::Object(i)) => {
                if let Some(set) = self.pads.get_mut(f) {
                    set.insert(i);
                }
                self.robot.insert(i);
                if let Some(Some(link)) = pad_links.get(f) {
                    self.arm.insert((*link, Touched::Object(i)));
                }
            }
            (Role::Link(l), Role::Object(i)) => {
                self.robot.insert(i);
                self.arm.insert((l, Touched::Object(i)));
            }
            (Role::Link(l), Role::Table) if !base_links.contains(&l) => {
                self.arm.insert((l, Touched::Table));
            }
            (Role::Pad(f), Role::Table) => {
                if let Some(Some(link)) = pad_links.get(f) {
                    self.arm.insert((*link, Touched::Table));
                }
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_round_trip_through_user_data() {
        for r in [Role::Table, Role::Object(7), Role::Link(3), Role::Pad(1)] {
            assert_eq!(Role::decode(r.encode()), Some(r));
        }
        assert_eq!(Role::decode(0), None);
    }
}
