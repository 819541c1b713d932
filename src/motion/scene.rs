//! Building a [`CollisionWorld`] from a [`Scene`].
//!
//! The table becomes the box `table` under its top face; every object becomes an obstacle
//! named by its id (movable objects too: the arm must not sweep through a can it is not
//! grasping; the interpreter [`CollisionWorld::attach`]es the one it picks). Scene positions
//! are in the scene frame; the robot base's position is subtracted to get the robot base
//! frame (the base is not rotated). Scene cylinders are z-aligned, as ours are.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::collision::{CollisionError, CollisionWorld, ObstacleShape};
use crate::robot::{Pose, Robot};
use crate::scene::{Scene, Shape};

/// Id of the table obstacle.
pub const TABLE_ID: &str = "table";

impl CollisionWorld {
    /// The scene's robot (the embedded Panda, or the scene's URDF) among the scene's table and
    /// objects, with safety margin `margin` metres.
    pub fn from_scene(scene: &Scene, margin: f64) -> Result<CollisionWorld, CollisionError> {
        let robot = Robot::for_scene(scene).map_err(CollisionError::Robot)?;
        Self::from_scene_with(robot, scene, margin)
    }

    /// [`CollisionWorld::from_scene`] with a robot the caller already has.
    pub fn from_scene_with(
        robot: Robot,
        scene: &Scene,
        margin: f64,
    ) -> Result<CollisionWorld, CollisionError> {
        let mut world = CollisionWorld::new(robot, margin);
        let base = Vector3::from(scene.robot.base);
        let t = &scene.table;
        world.add_box(
            TABLE_ID,
            Pose::translation(
                t.center[0] - base.x,
                t.center[1] - base.y,
                t.top_z - t.thickness / 2.0 - base.z,
            ),
            Vector3::new(t.size[0] / 2.0, t.size[1] / 2.0, t.thickness / 2.0),
        )?;
        for object in &scene.objects {
            let p = Vector3::from(object.pose.position) - base;
            let pose = Isometry3::from_parts(
                Translation3::from(p),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), object.pose.yaw),
            );
            let shape = match object.shape {
                Shape::Box { size } => ObstacleShape::Box {
                    half_extents: Vector3::from(size) / 2.0,
                },
                Shape::Cylinder { radius, height } => ObstacleShape::Cylinder {
                    radius,
                    half_height: height / 2.0,
                },
                Shape::Sphere { radius } => ObstacleShape::Sphere { radius },
                Shape::Container { size, wall } => ObstacleShape::Container {
                    size: Vector3::from(size),
                    wall,
                },
            };
            world.add(&object.id, shape, pose)?;
        }
        Ok(world)
    }
}
