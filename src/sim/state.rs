//! The simulator's state as plain data: what a query returns and what a snapshot saves.
//!
//! [`SimState`] is everything needed to continue a run from where an episode ended (object
//! poses and velocities, arm joints, gripper, time). It round-trips through JSON. A world
//! restored from it continues deterministically, but not bit-identically to the run it was
//! taken from: rapier's contact cache and warm-start impulses are not part of the state.

use serde::{Deserialize, Serialize};

use super::gripper::Gripper;

/// Version of the [`SimState`] format.
pub const STATE_FORMAT: u32 = 1;

/// Pose and motion of one object, in the scene frame (metres, radians, seconds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObjectState {
    /// The object's id in the scene.
    pub id: String,
    /// Centre of the bounding box.
    pub position: [f64; 3],
    /// Heading: the angle of the object's x axis projected on the table, about z.
    pub yaw: f64,
    /// Orientation as a unit quaternion `[x, y, z, w]`.
    pub rotation: [f64; 4],
    /// Linear velocity of the centre of mass, m/s.
    pub linear_velocity: [f64; 3],
    /// Angular velocity, rad/s.
    #[serde(default)]
    pub angular_velocity: [f64; 3],
}

/// A saved simulation, enough to continue it with `World::from_state`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimState {
    /// Format version; must be [`STATE_FORMAT`].
    #[schemars(extend("const" = STATE_FORMAT))]
    pub format: u32,
    /// Simulated time, seconds.
    pub time: f64,
    /// Physics steps taken.
    pub steps: u64,
    /// Arm joint positions, radians, base first.
    pub arm_joints: Vec<f64>,
    /// Gripper opening, command and contact memory.
    pub gripper: Gripper,
    /// Every movable and fixed object, scene order.
    pub objects: Vec<ObjectState>,
}

impl SimState {
    /// Serialise as pretty JSON.
    pub fn to_json_string(&self) -> String {
        // Plain data with finite numbers cannot fail to serialise.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Parse JSON written by [`SimState::to_json_string`].
    pub fn from_json_str(text: &str) -> Result<SimState, serde_json::Error> {
        serde_json::from_str(text)
    }

    /// Every problem that keeps this state from being restored: wrong format, non-finite
    /// numbers, an impossible gripper.
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.format != STATE_FORMAT {
            out.push(format!(
                "state format is {}, but this vlamotor reads format {STATE_FORMAT}",
                self.format
            ));
        }
        if !self.time.is_finite() || self.time < 0.0 {
            out.push(format!("time {} must be a non-negative number", self.time));
        }
        if self.arm_joints.iter().any(|v| !v.is_finite()) {
            out.push("arm_joints must be finite numbers".to_string());
        }
        let g = &self.gripper;
        let pair = |v: Option<[f64; 2]>| v.is_some_and(|v| v.iter().any(|x| !x.is_finite()));
        if !g.width.is_finite()
            || !g.target.is_finite()
            || g.contact_width.is_some_and(|w| !w.is_finite())
            || pair(g.fingers)
            || pair(g.setpoints)
        {
            out.push("gripper widths must be finite numbers".to_string());
        }
        if !g.force.is_finite() || g.force < 0.0 {
            out.push(format!(
                "gripper force {} must be a non-negative number",
                g.force
            ));
        }
        for o in &self.objects {
            let numbers = o
                .position
                .iter()
                .chain(&o.rotation)
                .chain(&o.linear_velocity)
                .chain(&o.angular_velocity);
            if numbers.clone().any(|v| !v.is_finite()) {
                out.push(format!(
                    "object `{}` has a non-finite pose or velocity",
                    o.id
                ));
            }
            let n: f64 = o.rotation.iter().map(|v| v * v).sum::<f64>().sqrt();
            if (n - 1.0).abs() > 1e-3 {
                out.push(format!(
                    "object `{}` rotation has norm {n:.4}, not a unit quaternion",
                    o.id
                ));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn problems_name_bad_numbers() {
        let s = SimState {
            format: 2,
            time: f64::NAN,
            steps: 0,
            arm_joints: vec![0.0, f64::INFINITY],
            gripper: Gripper {
                force: f64::NAN,
                setpoints: Some([0.0, f64::INFINITY]),
                ..Gripper::at(f64::NAN)
            },
            objects: vec![ObjectState {
                id: "cube".into(),
                position: [0.0; 3],
                yaw: 0.0,
                rotation: [0.0, 0.0, 0.0, 2.0],
                linear_velocity: [0.0; 3],
                angular_velocity: [0.0; 3],
            }],
        };
        let p = s.problems();
        assert_eq!(p.len(), 6, "{p:?}");
    }

    #[test]
    fn states_saved_by_the_kinematic_gripper_still_load() {
        // Before the loss time, and with it (a field the force-limited fingers dropped).
        for extra in ["", r#", "lost_for": 0.01"#] {
            let text = format!(
                r#"{{
                "format": 1, "time": 1.5, "steps": 360, "arm_joints": [0.0],
                "gripper": {{ "width": 0.05, "target": 0.0, "contact_width": 0.052, "force": 19.0{extra} }},
                "objects": []
            }}"#
            );
            let s = SimState::from_json_str(&text).expect("old state parses");
            assert_eq!((s.gripper.fingers, s.gripper.setpoints), (None, None));
            assert_eq!(s.gripper.fingers(), [0.025, 0.025]);
            assert!(s.problems().is_empty(), "{:?}", s.problems());
        }
    }
}
