//! The pinhole camera: where it is, where it looks, and how pixels map to rays.
//!
//! Convention (OpenCV's): the camera frame has x to the right of the image, y down it and
//! z along the optical axis, so pixel `(u, v)` has `u` growing rightwards and `v`
//! downwards. `PinholeCamera::rotation` takes camera-frame vectors to the world frame.
//! Pixel centres are at half-integer coordinates; the image centre is `(w/2, h/2)`.

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::RenderError;
use super::perturb::CameraPerturbation;
use crate::scene::{self, Table};

/// Largest accepted image side in pixels: larger images are almost certainly a typo
/// (and would take seconds and hundreds of megabytes).
pub const MAX_IMAGE_SIDE: u32 = 4096;

/// Refuse image sizes the renderer cannot or will not draw: a zero side, or a side over
/// [`MAX_IMAGE_SIDE`].
pub fn check_image_size(width: u32, height: u32) -> Result<(), RenderError> {
    if width == 0 || height == 0 {
        return Err(RenderError::EmptyImage { width, height });
    }
    if width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(RenderError::ImageTooLarge {
            width,
            height,
            max: MAX_IMAGE_SIDE,
        });
    }
    Ok(())
}

/// A pinhole camera with a vertical field of view.
#[derive(Debug, Clone, PartialEq)]
pub struct PinholeCamera {
    /// Optical centre, metres, world frame.
    pub eye: Point3<f64>,
    /// Camera frame (x right, y down, z forward) to world frame.
    pub rotation: Rotation3<f64>,
    /// Vertical field of view in degrees, in (0, 180).
    pub fov_y_deg: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

/// The named viewpoints of `vlamotor render --camera`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraView {
    /// The scene's own camera, or [`CameraView::Front`] when it has none.
    Scene,
    /// Facing the robot across the table, from about (1.3, 0, 0.8) for the default table.
    Front,
    /// Straight down onto the table centre from 1.5 m above it, image up = +x.
    Top,
    /// From the robot's right (−y), level with a point 0.6 m above the table.
    Side,
}

/// Where a wrist camera sits on the hand.
#[derive(Debug, Clone, PartialEq)]
pub struct WristMount {
    /// Camera frame (x right, y down, z forward) in the hand frame.
    pub hand_to_camera: Isometry3<f64>,
    /// Vertical field of view in degrees.
    pub fov_y_deg: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl WristMount {
    /// A camera on the Panda's flange, 9 cm off the hand's z axis along hand +x, looking
    /// along the approach axis (hand z) and tilted so the optical axis crosses it 25 cm
    /// ahead, past the fingertips (the TCP is 10.3 cm along hand z). The finger axis (hand y)
    /// is horizontal in the image and the fingers appear below its centre, as on the usual
    /// wrist-camera mounts.
    pub fn panda_default(width: u32, height: u32) -> WristMount {
        const OFFSET: f64 = 0.09;
        const AIM: f64 = 0.25;
        // Camera x = hand y and camera y (down) = hand −x, i.e. 90° about hand z; then a
        // tilt about camera x that turns the optical axis down, towards the hand axis.
        let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -OFFSET.atan2(AIM));
        WristMount {
            hand_to_camera: Isometry3::from_parts(Translation3::new(OFFSET, 0.0, 0.0), turn * tilt),
            fov_y_deg: 70.0,
            width,
            height,
        }
    }

    /// Check the size and field of view before any hand pose is known.
    pub fn validate(&self) -> Result<(), RenderError> {
        PinholeCamera::wrist(&Isometry3::identity(), self).map(|_| ())
    }
}

impl PinholeCamera {
    /// A camera at `eye` whose optical axis passes through `target`, with the world's z axis
    /// up in the image (world +x is image-up when looking straight down or up).
    pub fn look_at(
        eye: [f64; 3],
        target: [f64; 3],
        fov_y_deg: f64,
        width: u32,
        height: u32,
    ) -> Result<PinholeCamera, RenderError> {
        check_finite("camera position", &eye)?;
        check_finite("camera look_at", &target)?;
        let eye = Point3::from(eye);
        let target = Point3::from(target);
        let forward = target - eye;
        if forward.norm() < 1e-9 {
            return Err(RenderError::LookAtIsPosition {
                position: eye.coords.into(),
            });
        }
        let forward = forward.normalize();
        let mut right = forward.cross(&Vector3::z());
        if right.norm() < 1e-6 {
            right = forward.cross(&Vector3::x());
        }
        let right = right.normalize();
        let down = forward.cross(&right);
        let rotation = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
            right, down, forward,
        ]));
        let camera = PinholeCamera {
            eye,
            rotation,
            fov_y_deg,
            width,
            height,
        };
        camera.validate()?;
        Ok(camera)
    }

    /// The camera a scene file describes.
    pub fn from_scene(camera: &scene::Camera) -> Result<PinholeCamera, RenderError> {
        PinholeCamera::look_at(
            camera.position,
            camera.look_at,
            camera.fov_deg,
            camera.width,
            camera.height,
        )
    }

    /// A named viewpoint of the scene, with the given image size and the scene camera's
    /// field of view (60° when it has none).
    pub fn view(
        view: CameraView,
        scene: &scene::Scene,
        width: u32,
        height: u32,
    ) -> Result<PinholeCamera, RenderError> {
        let fov = scene.camera.as_ref().map_or(60.0, |c| c.fov_deg);
        let t: &Table = &scene.table;
        let centre = [t.center[0], t.center[1], t.top_z];
        let (eye, target) = match view {
            CameraView::Scene => {
                if let Some(c) = &scene.camera {
                    return PinholeCamera::look_at(c.position, c.look_at, fov, width, height);
                }
                return PinholeCamera::view(CameraView::Front, scene, width, height);
            }
            CameraView::Front => ([centre[0] + 0.95, centre[1], centre[2] + 0.8], centre),
            CameraView::Top => ([centre[0], centre[1], centre[2] + 1.5], centre),
            CameraView::Side => (
                [centre[0], centre[1] - 1.3, centre[2] + 0.6],
                [centre[0], centre[1], centre[2] + 0.1],
            ),
        };
        PinholeCamera::look_at(eye, target, fov, width, height)
    }

    /// A camera fixed to the hand: `hand` is the hand pose in the world (from forward
    /// kinematics), `mount` where the camera sits on it.
    pub fn wrist(hand: &Isometry3<f64>, mount: &WristMount) -> Result<PinholeCamera, RenderError> {
        let pose = hand * mount.hand_to_camera;
        check_finite("hand position", &pose.translation.vector.into())?;
        let q = pose.rotation.coords;
        if !q.iter().all(|c| c.is_finite()) {
            return Err(RenderError::NotFinite {
                what: "hand orientation",
            });
        }
        let camera = PinholeCamera {
            eye: Point3::from(pose.translation.vector),
            rotation: pose.rotation.to_rotation_matrix(),
            fov_y_deg: mount.fov_y_deg,
            width: mount.width,
            height: mount.height,
        };
        camera.validate()?;
        Ok(camera)
    }

    /// The same camera with a different image size (the field of view stays vertical).
    pub fn with_size(mut self, width: u32, height: u32) -> Result<PinholeCamera, RenderError> {
        self.width = width;
        self.height = height;
        self.validate()?;
        Ok(self)
    }

    /// The camera moved by `p`: shifted along its own axes, then rotated about them.
    /// Everything in the image (background included) follows, because every ray is cast
    /// from the perturbed camera.
    pub fn perturbed(&self, p: &CameraPerturbation) -> Result<PinholeCamera, RenderError> {
        check_finite("camera shift", &p.shift)?;
        check_finite("camera rotation", &p.rotation_deg)?;
        let shift = self.rotation * Vector3::from(p.shift);
        let [rx, ry, rz] = p.rotation_deg.map(f64::to_radians);
        let local = Rotation3::from_euler_angles(rx, ry, rz);
        let camera = PinholeCamera {
            eye: self.eye + shift,
            rotation: self.rotation * local,
            ..self.clone()
        };
        camera.validate()?;
        Ok(camera)
    }

    /// Check the parameters a user controls: size, field of view, finite pose.
    pub fn validate(&self) -> Result<(), RenderError> {
        check_image_size(self.width, self.height)?;
        if !(self.fov_y_deg > 0.0 && self.fov_y_deg < 180.0) {
            return Err(RenderError::FieldOfView {
                fov_deg: self.fov_y_deg,
            });
        }
        check_finite("camera position", &self.eye.coords.into())?;
        if !self.rotation.matrix().iter().all(|c| c.is_finite()) {
            return Err(RenderError::NotFinite {
                what: "camera orientation",
            });
        }
        Ok(())
    }

    /// The same camera seeing only the central `fraction` of its frame's sides, at the
    /// same image size: its field of view narrows so that `tan(fov / 2)` scales by
    /// `fraction`.
    pub fn cropped(&self, fraction: f64) -> Result<PinholeCamera, RenderError> {
        if !(fraction.is_finite() && fraction > 0.0 && fraction <= 1.0) {
            return Err(RenderError::Crop { fraction });
        }
        if fraction == 1.0 {
            // Exactly the same camera: the round trip through tan and atan would move the
            // field of view in its last bit, and every pixel with it.
            return Ok(self.clone());
        }
        let half = (0.5 * self.fov_y_deg.to_radians()).tan() * fraction;
        let camera = PinholeCamera {
            fov_y_deg: 2.0 * half.atan().to_degrees(),
            ..self.clone()
        };
        camera.validate()?;
        Ok(camera)
    }

    /// Focal length in pixels (the same horizontally and vertically: square pixels).
    pub fn focal_px(&self) -> f64 {
        0.5 * f64::from(self.height) / (0.5 * self.fov_y_deg.to_radians()).tan()
    }

    /// Project a world point: `(u, v, z_depth)` in pixels and metres, or `None` when it is
    /// not in front of the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let c = self.rotation.inverse() * (p - self.eye);
        if c.z <= 1e-9 {
            return None;
        }
        let f = self.focal_px();
        Some((
            f * c.x / c.z + 0.5 * f64::from(self.width),
            f * c.y / c.z + 0.5 * f64::from(self.height),
            c.z,
        ))
    }

    /// World direction of the ray through image point `(u, v)`, scaled so its component
    /// along the optical axis is 1 (so a hit at ray parameter t has z-depth t).
    pub fn ray_dir(&self, u: f64, v: f64) -> Vector3<f64> {
        let f = self.focal_px();
        let x = (u - 0.5 * f64::from(self.width)) / f;
        let y = (v - 0.5 * f64::from(self.height)) / f;
        self.rotation * Vector3::new(x, y, 1.0)
    }
}

fn check_finite(what: &'static str, v: &[f64; 3]) -> Result<(), RenderError> {
    if v.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(RenderError::NotFinite { what })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn front_camera_axes() {
        let c = PinholeCamera::look_at([1.0, 0.0, 0.0], [0.0, 0.0, 0.0], 60.0, 64, 48).unwrap();
        let m = c.rotation.matrix();
        assert!((m.column(0) - Vector3::y()).norm() < 1e-12, "right is +y");
        assert!((m.column(1) + Vector3::z()).norm() < 1e-12, "down is −z");
        let (u, v, z) = c.project(&Point3::origin()).unwrap();
        assert!((u - 32.0).abs() < 1e-9 && (v - 24.0).abs() < 1e-9 && (z - 1.0).abs() < 1e-12);
        // A point above the target appears above the centre.
        let (_, v, _) = c.project(&Point3::new(0.0, 0.0, 0.1)).unwrap();
        assert!(v < 24.0);
    }

    #[test]
    fn top_camera_has_x_up() {
        let c = PinholeCamera::look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], 60.0, 64, 64).unwrap();
        let (_, v, _) = c.project(&Point3::new(0.1, 0.0, 0.0)).unwrap();
        assert!(v < 32.0, "+x is up in the image");
    }

    #[test]
    fn ray_and_project_agree() {
        let c = PinholeCamera::look_at([1.2, 0.3, 0.7], [0.3, -0.1, 0.0], 50.0, 80, 60).unwrap();
        let d = c.ray_dir(10.5, 50.5);
        let p = c.eye + d * 0.8;
        let (u, v, z) = c.project(&p).unwrap();
        assert!((u - 10.5).abs() < 1e-9 && (v - 50.5).abs() < 1e-9 && (z - 0.8).abs() < 1e-12);
    }

    #[test]
    fn a_crop_sees_the_centre_of_a_larger_frame() {
        let full =
            PinholeCamera::look_at([1.3, 0.0, 0.8], [0.35, 0.0, 0.0], 60.0, 128, 128).unwrap();
        let half = PinholeCamera {
            width: 64,
            height: 64,
            ..full.clone()
        }
        .cropped(0.5)
        .unwrap();
        for p in [[0.4, 0.1, 0.05], [0.55, -0.12, 0.0], [0.3, 0.0, 0.2]] {
            let (u, v, _) = full.project(&Point3::from(p)).unwrap();
            let (uc, vc, _) = half.project(&Point3::from(p)).unwrap();
            assert!((uc - (u - 32.0)).abs() < 1e-9 && (vc - (v - 32.0)).abs() < 1e-9);
        }
        assert_eq!(full.cropped(1.0).unwrap(), full);
        for bad in [0.0, -0.5, 1.5, f64::NAN] {
            assert!(matches!(full.cropped(bad), Err(RenderError::Crop { .. })));
        }
    }

    #[test]
    fn bad_parameters_are_errors() {
        let at = |fov, w, h| PinholeCamera::look_at([1.0, 0.0, 1.0], [0.0; 3], fov, w, h);
        assert!(matches!(
            at(60.0, 0, 10),
            Err(RenderError::EmptyImage { .. })
        ));
        assert!(matches!(
            at(60.0, 5000, 10),
            Err(RenderError::ImageTooLarge { .. })
        ));
        assert!(matches!(
            at(0.0, 10, 10),
            Err(RenderError::FieldOfView { .. })
        ));
        assert!(matches!(
            at(180.0, 10, 10),
            Err(RenderError::FieldOfView { .. })
        ));
        assert!(matches!(
            at(f64::NAN, 10, 10),
            Err(RenderError::FieldOfView { .. })
        ));
        assert!(matches!(
            PinholeCamera::look_at([1.0; 3], [1.0; 3], 60.0, 10, 10),
            Err(RenderError::LookAtIsPosition { .. })
        ));
        assert!(matches!(
            PinholeCamera::look_at([f64::INFINITY, 0.0, 0.0], [0.0; 3], 60.0, 10, 10),
            Err(RenderError::NotFinite { .. })
        ));
    }

    #[test]
    fn wrist_camera_looks_along_the_approach_axis() {
        // Hand pointing straight down (hand z = −world z) above the origin.
        let hand = Isometry3::from_parts(
            Translation3::new(0.4, 0.0, 0.5),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        let c = PinholeCamera::wrist(&hand, &WristMount::panda_default(64, 64)).unwrap();
        let forward = c.rotation * Vector3::z();
        assert!(forward.z < -0.9, "{forward:?}");
        // The point 25 cm along the approach axis is at the image centre…
        let p = hand * Point3::new(0.0, 0.0, 0.25);
        let (u, v, _) = c.project(&p).unwrap();
        assert!(
            (u - 32.0).abs() < 1e-6 && (v - 32.0).abs() < 1e-6,
            "{u} {v}"
        );
        // …the fingertips (±4 cm along hand y, 11 cm ahead) lie left and right, below it.
        let (u1, v1, _) = c.project(&(hand * Point3::new(0.0, 0.04, 0.11))).unwrap();
        let (u2, v2, _) = c.project(&(hand * Point3::new(0.0, -0.04, 0.11))).unwrap();
        assert!(
            u1 > 32.0 && u2 < 32.0 && v1 > 32.0 && v2 > 32.0,
            "{u1} {v1} {u2} {v2}"
        );
    }
}
