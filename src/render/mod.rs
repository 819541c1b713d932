//! A CPU renderer of scenes: RGB, depth and instance segmentation from a pinhole camera.
//!
//! **What it draws.** The table (a checkered box), the scene's objects (boxes, upright
//! cylinders, spheres, containers as five boxes) and, when given, the robot as primitives
//! already posed in the world ([`RobotGeometry`]: link capsules, finger boxes). The tracer
//! knows no kinematics; [`RobotGeometry::posed`] builds the primitives from the robot
//! model's forward kinematics at a joint configuration.
//!
//! **How.** Ray casting against the analytic solids (`primitives`), not triangle
//! rasterisation: every shape here has a closed-form ray intersection, so images are
//! exact (a cylinder's silhouette is round at any size, the depth of a plane is exact to
//! rounding), there is no tessellation to choose or cache, and a pixel's depth and id come
//! with its colour for free. With tens of solids and tile culling (`trace`: each
//! solid's projected box, then each 16 × 16 tile's frustum against the solid's exact support
//! function, which also culls the solids straddling the camera plane, such as the hand a
//! wrist camera rides on) a 224 × 224 frame costs a few milliseconds; a BVH would not pay
//! for itself.
//! Arithmetic is `f64` (nalgebra) throughout — on a CPU, scalar `f64` costs what `f32`
//! does, and the depth test needs millimetres at metres — and images are stored as `u8`
//! sRGB, `f32` metres and `u16` ids.
//!
//! **Conventions.** Depth is z-depth along the optical axis in metres; background pixels
//! have depth 0 ([`DepthImage::NO_HIT`]) and id 0. Ids: 0 background, 1 table, 2 robot,
//! 3 + i scene object i ([`InstanceMap`]). Colours in scenes are linear RGB; images are
//! sRGB. One directional light from above and in front, Lambert shading with an ambient
//! term and hard shadows, scaled by the lighting intensity as a camera's partial
//! auto-exposure leaves it ([`exposed`]) and clipped, so a very bright scene still
//! saturates in its highlights. Deterministic: the same inputs give the same bytes
//! on any thread count.
//!
//! **Perturbations** ([`perturb`]): VLATest's lighting factor and camera jitter as data, with
//! a seeded sampler. **Wrist cameras**: [`PinholeCamera::wrist`] from a hand pose.
//! **Contact sheets** ([`sheet`]): frames in a grid with captions in a built-in font.

mod arm;
pub mod camera;
pub mod font;
pub mod image;
pub mod perturb;
mod primitives;
mod shadow;
pub mod sheet;
mod trace;
mod world;

pub use arm::link_pose;
pub use camera::{CameraView, MAX_IMAGE_SIDE, PinholeCamera, WristMount, check_image_size};
pub use image::{DepthImage, RgbImage, SegImage, differing_fraction};
pub use perturb::{CameraPerturbation, Perturbation, PerturbationRanges};
pub use sheet::{SheetOptions, contact_sheet, sheet_size};
pub use trace::{AUTO_EXPOSURE, Frame, RenderOptions, exposed};
pub use world::{
    Capsule, Instance, InstanceKind, InstanceMap, ObjectPose, OrientedBox, OrientedCylinder,
    RobotGeometry, SEG_BACKGROUND, SEG_FIRST_OBJECT, SEG_ROBOT, SEG_TABLE, World,
};

/// Why nothing could be rendered. Every variant is a parameter a user controls.
#[derive(Debug, Clone, PartialEq, thiserror::Error, miette::Diagnostic)]
pub enum RenderError {
    /// Width or height is zero.
    #[error("the image is {width} × {height} pixels; both sides must be at least 1")]
    #[diagnostic(code(render::empty_image), help("give a size such as 224 × 224"))]
    EmptyImage {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
    },
    /// A side exceeds [`MAX_IMAGE_SIDE`].
    #[error("the image is {width} × {height} pixels; at most {max} per side is accepted")]
    #[diagnostic(
        code(render::image_too_large),
        help("policies take 224 × 224 or 256 × 256; render at most {max} pixels per side")
    )]
    ImageTooLarge {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
        /// The limit.
        max: u32,
    },
    /// The vertical field of view is not strictly between 0° and 180°.
    #[error("field of view {fov_deg}° is outside (0°, 180°)")]
    #[diagnostic(
        code(render::fov),
        help("the field of view is vertical and in degrees; 40°–70° is typical for table cameras")
    )]
    FieldOfView {
        /// The value given.
        fov_deg: f64,
    },
    /// A crop of the camera's frame is not a fraction in (0, 1].
    #[error("a crop of {fraction} of the camera's frame is not in (0, 1]")]
    #[diagnostic(
        code(render::crop),
        help("the crop is the central part of the frame to see, e.g. 0.5 for half of each side")
    )]
    Crop {
        /// The value given.
        fraction: f64,
    },
    /// The camera looks at its own position, so it has no direction.
    #[error("the camera looks at its own position {position:?}")]
    #[diagnostic(
        code(render::look_at),
        help("set `look_at` to the point the camera should centre, e.g. the table centre")
    )]
    LookAtIsPosition {
        /// The position.
        position: [f64; 3],
    },
    /// A coordinate or angle is NaN or infinite.
    #[error("the {what} is not finite")]
    #[diagnostic(code(render::not_finite))]
    NotFinite {
        /// Which parameter.
        what: &'static str,
    },
    /// The lighting factor is negative or not finite.
    #[error("lighting factor {scale} must be a finite number ≥ 0")]
    #[diagnostic(code(render::lighting), help("VLATest's range is 0.05 to 20"))]
    Lighting {
        /// The value given.
        scale: f64,
    },
    /// Scene or robot geometry that cannot be drawn.
    #[error("cannot draw {what}: {problem}")]
    #[diagnostic(code(render::geometry))]
    BadGeometry {
        /// The table, an object or a robot primitive.
        what: String,
        /// What is wrong.
        problem: String,
    },
    /// More objects than segmentation ids.
    #[error("the scene has {count} objects; segmentation ids allow at most 65532")]
    #[diagnostic(code(render::too_many_objects))]
    TooManyObjects {
        /// Number of objects.
        count: usize,
    },
    /// A contact sheet needs at least one frame.
    #[error("a contact sheet needs at least one frame")]
    #[diagnostic(code(render::empty_sheet))]
    EmptySheet,
    /// The contact sheet would exceed the size limit.
    #[error("the contact sheet would be {width} × {height} pixels; at most {max} per side")]
    #[diagnostic(code(render::sheet_too_large), help("use fewer or smaller frames"))]
    SheetTooLarge {
        /// Sheet width.
        width: u64,
        /// Sheet height.
        height: u64,
        /// The limit.
        max: u32,
    },
    /// An image buffer whose length does not match its width and height.
    #[error("{what} is {width} × {height} pixels but holds {len} bytes")]
    #[diagnostic(code(render::bad_buffer))]
    BadBuffer {
        /// Which image.
        what: String,
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
        /// Its data length.
        len: usize,
    },
    /// PNG encoding or decoding failed.
    #[error("PNG: {0}")]
    #[diagnostic(code(render::png))]
    Png(String),
}

/// A view that rendered but probably is not what was meant.
#[derive(Debug, Clone, PartialEq, thiserror::Error, miette::Diagnostic)]
pub enum RenderWarning {
    /// The camera's optical centre is inside a solid, which it cannot see from inside.
    #[error("the camera is inside {what}, which is invisible from there")]
    #[diagnostic(
        code(render::camera_inside),
        severity(Warning),
        help("move the camera out of it, or check the scene's units (metres)")
    )]
    CameraInside {
        /// What it is inside ("object `coke_can`", "the table").
        what: String,
    },
    /// No pixel shows the table, the robot or an object.
    #[error("the camera sees neither the table nor any object")]
    #[diagnostic(
        code(render::looks_at_nothing),
        severity(Warning),
        help(
            "point `look_at` at the table (its centre is at `table.center`, height `table.top_z`)"
        )
    )]
    LooksAtNothing,
}
