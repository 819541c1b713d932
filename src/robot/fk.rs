//! Forward kinematics and the geometric Jacobian.
//!
//! Everything here is f64 nalgebra and allocation-free on the `*_into` paths, because IK and
//! collision checking call it millions of times.

use nalgebra::{Isometry3, Matrix6xX, Translation3, UnitQuaternion, Vector3};

use super::chain::{Chain, JointKind};
use super::{JointConfig, Pose, Robot};

/// Transform from the previous chain frame to joint `i`'s frame at position `q`: the fixed
/// origin followed by the joint's motion, composed without a full isometry product.
#[inline]
fn joint_transform(chain: &Chain, i: usize, q: f64) -> Pose {
    let joint = &chain.joints[i];
    match joint.kind {
        JointKind::Revolute => Isometry3::from_parts(
            joint.origin.translation,
            joint.origin.rotation * UnitQuaternion::from_axis_angle(&joint.axis, q),
        ),
        JointKind::Prismatic => {
            let d = joint.origin.rotation * (joint.axis.into_inner() * q);
            Isometry3::from_parts(
                Translation3::from(joint.origin.translation.vector + d),
                joint.origin.rotation,
            )
        }
    }
}

impl Robot {
    /// Pose of the tip link in the base frame.
    ///
    /// `q` must have [`Robot::dof`] entries; extra entries are ignored and missing ones read
    /// as 0 (callers validate user input with [`Robot::check_joints`]).
    pub fn fk(&self, q: &JointConfig) -> Pose {
        self.fk_slice(q.as_slice())
    }

    /// [`Robot::fk`] on a plain slice.
    pub fn fk_slice(&self, q: &[f64]) -> Pose {
        let chain = &self.chain;
        let mut pose = Pose::identity();
        for i in 0..chain.dof() {
            let qi = q.get(i).copied().unwrap_or(0.0);
            pose *= joint_transform(chain, i, qi);
        }
        pose * chain.tip_offset
    }

    /// Every frame of the robot (see `chain` for the numbering) into `out`, for joint
    /// positions `q` and a gripper opening `width` (metres between the fingers).
    pub fn frames_into(&self, q: &[f64], width: f64, out: &mut Vec<Pose>) {
        let chain = &self.chain;
        out.clear();
        let mut pose = Pose::identity();
        out.push(pose);
        for i in 0..chain.dof() {
            let qi = q.get(i).copied().unwrap_or(0.0);
            pose *= joint_transform(chain, i, qi);
            out.push(pose);
        }
        for k in 0..chain.side_frames.len() {
            let parent = out[chain.side_frames[k].parent];
            out.push(parent * chain.side_frame_pose(k, width / 2.0));
        }
    }

    /// Pose of every link in the base frame, in URDF order, for `q` and gripper `width`.
    pub fn link_poses(&self, q: &JointConfig, width: f64) -> Vec<(String, Pose)> {
        let mut frames = Vec::new();
        self.frames_into(q.as_slice(), width, &mut frames);
        self.chain
            .links
            .iter()
            .map(|l| (l.name.clone(), frames[l.frame] * l.offset))
            .collect()
    }

    /// The geometric Jacobian of the tip at `q`: rows are linear velocity (x, y, z) then
    /// angular velocity (x, y, z) in the base frame, one column per joint.
    pub fn jacobian(&self, q: &JointConfig) -> Matrix6xX<f64> {
        let mut j = Matrix6xX::zeros(self.dof());
        self.fk_jacobian_into(q.as_slice(), &mut j);
        j
    }

    /// Tip pose and Jacobian at once, writing the Jacobian into `jac` (6 × dof).
    pub(crate) fn fk_jacobian_into(&self, q: &[f64], jac: &mut Matrix6xX<f64>) -> Pose {
        let chain = &self.chain;
        let n = chain.dof();
        // Axis and origin of each joint in the base frame; reused for the columns below.
        let mut axes = [Vector3::zeros(); 16];
        let mut origins = [Vector3::zeros(); 16];
        let mut big_axes = Vec::new();
        let mut big_origins = Vec::new();
        let use_stack = n <= 16;
        if !use_stack {
            big_axes.resize(n, Vector3::zeros());
            big_origins.resize(n, Vector3::zeros());
        }
        let mut pose = Pose::identity();
        for i in 0..n {
            let qi = q.get(i).copied().unwrap_or(0.0);
            let frame = pose * chain.joints[i].origin;
            let axis = frame.rotation * chain.joints[i].axis.into_inner();
            if use_stack {
                axes[i] = axis;
                origins[i] = frame.translation.vector;
            } else {
                big_axes[i] = axis;
                big_origins[i] = frame.translation.vector;
            }
            pose *= joint_transform(chain, i, qi);
        }
        let tip = pose * chain.tip_offset;
        let p = tip.translation.vector;
        for i in 0..n {
            let (z, o) = if use_stack {
                (axes[i], origins[i])
            } else {
                (big_axes[i], big_origins[i])
            };
            let (lin, ang) = match chain.joints[i].kind {
                JointKind::Revolute => (z.cross(&(p - o)), z),
                JointKind::Prismatic => (z, Vector3::zeros()),
            };
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&ang);
        }
        tip
    }
}
