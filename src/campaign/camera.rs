//! Camera observations for policies that look: at every control step the scene camera
//! (and, when asked, a wrist camera) is rendered from the live simulation.
//!
//! The scene camera is the case's own: `generate` writes the case's camera jitter and
//! lighting factor into the scene, so a perturbed case is seen perturbed. The wrist camera
//! rides on the hand ([`WristMount::panda_default`]). Policies that do not look (the
//! scripted expert, the state-based learned policy) ask for nothing and cost nothing.

use crate::exec::frames::{Filmer, Moment, Viewpoint};
use crate::render::{
    CameraView, PinholeCamera, RenderError, RenderOptions, RgbImage, WristMount, check_image_size,
};
use crate::robot::Robot;
use crate::scene::Scene;
use crate::sim::World;

/// The image side policies take unless they ask for another (OpenVLA's and π0's inputs).
pub const DEFAULT_IMAGE_SIDE: u32 = 224;

/// What a policy wants to see at each control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraRequest {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// The central part of the scene camera's frame to see, as a fraction of its sides
    /// (1: the whole frame). The fraction is rendered at the full size, so a crop is a
    /// zoom, as a policy's centre crop of a larger frame would see it.
    pub crop: f64,
    /// Also render the wrist camera.
    pub wrist: bool,
}

impl Default for CameraRequest {
    fn default() -> Self {
        CameraRequest {
            width: DEFAULT_IMAGE_SIDE,
            height: DEFAULT_IMAGE_SIDE,
            crop: 1.0,
            wrist: true,
        }
    }
}

impl CameraRequest {
    /// Refuse sizes the renderer refuses, before an episode starts.
    pub fn validate(&self) -> Result<(), RenderError> {
        check_image_size(self.width, self.height)?;
        if !(self.crop.is_finite() && self.crop > 0.0 && self.crop <= 1.0) {
            return Err(RenderError::Crop {
                fraction: self.crop,
            });
        }
        Ok(())
    }

    /// The scene camera this request sees on `scene`.
    pub fn scene_camera(&self, scene: &Scene) -> Result<PinholeCamera, RenderError> {
        PinholeCamera::view(CameraView::Scene, scene, self.width, self.height)?.cropped(self.crop)
    }
}

/// The images of one control step.
#[derive(Debug, Clone)]
pub struct CameraImages {
    /// The scene camera.
    pub scene: RgbImage,
    /// The wrist camera, when asked for.
    pub wrist: Option<RgbImage>,
}

/// Renders a scene's cameras from a live world.
#[derive(Debug, Clone)]
pub struct Cameras<'a> {
    scene_filmer: Filmer<'a>,
    wrist_filmer: Option<Filmer<'a>>,
}

impl<'a> Cameras<'a> {
    /// The cameras `request` asks for on `scene`, whose robot is `robot`.
    pub fn new(
        scene: &'a Scene,
        robot: &Robot,
        request: &CameraRequest,
    ) -> Result<Cameras<'a>, RenderError> {
        request.validate()?;
        let front = request.scene_camera(scene)?;
        // Every core on each image (the renderer splits an image into bands): the two
        // cameras cost very different times, so splitting each image balances better than
        // giving each camera a core.
        let options = RenderOptions::default();
        let scene_filmer =
            Filmer::new(scene, Some(robot.clone()), Viewpoint::Fixed(front), options);
        let wrist_filmer = request.wrist.then(|| {
            Filmer::new(
                scene,
                Some(robot.clone()),
                Viewpoint::Wrist(WristMount::panda_default(request.width, request.height)),
                options,
            )
        });
        Ok(Cameras {
            scene_filmer,
            wrist_filmer,
        })
    }

    /// The images of `world` as it is now.
    pub fn capture(&self, world: &World) -> Result<CameraImages, RenderError> {
        let moment = Moment::from_state(&world.snapshot());
        // Build the posed world once: both cameras look at the same instant.
        let drawn = self.scene_filmer.world(&moment)?;
        let scene_camera = self.scene_filmer.camera(&moment)?;
        let scene = drawn
            .render(&scene_camera, self.scene_filmer.options())?
            .rgb;
        let wrist = match &self.wrist_filmer {
            Some(filmer) => {
                let camera = filmer.camera(&moment)?;
                Some(drawn.render(&camera, filmer.options())?.rgb)
            }
            None => None,
        };
        Ok(CameraImages { scene, wrist })
    }
}
