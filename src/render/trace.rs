//! The ray caster: one primary ray per pixel centre, nearest entering hit, Lambert shading
//! with a shadow ray, and a direction-based background.
//!
//! Speed comes from two cheap cullings rather than a hierarchy (a scene has tens of solids,
//! so building a BVH would cost more than it saves): each solid's bounding box is projected
//! into the image once per frame, and the image is cut into 16 × 16 tiles, each with the
//! short list of solids whose projection touches it; a pixel then tests only the solids
//! whose screen rectangle contains it. Bands of tile rows go to worker threads in turn
//! (`std::thread::scope`), so the output does not depend on the thread count.

use std::sync::OnceLock;

use nalgebra::Vector3;

use super::camera::PinholeCamera;
use super::image::{DepthImage, RgbImage, SegImage};
use super::primitives::Ray;
use super::shadow::light_dir;
use super::world::{Item, Material, SEG_BACKGROUND, World};
use super::{RenderError, RenderWarning};

/// Side of a culling tile in pixels.
const TILE: usize = 16;
/// Images with fewer pixels than this render on one thread when the count is automatic.
const SMALL_IMAGE: usize = 128 * 128;
/// Share of light that reaches every surface regardless of orientation.
const AMBIENT: f32 = 0.3;
/// Share of light from the directional lamp at normal incidence.
const DIFFUSE: f32 = 0.7;

/// How to render a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Factor on the world's lighting intensity (a lighting perturbation).
    pub lighting_scale: f64,
    /// Cast shadow rays towards the light.
    pub shadows: bool,
    /// Worker threads; 0 picks the machine's parallelism (at most 8), or the calling thread
    /// alone for images under 128 × 128 pixels, where starting threads costs more than it
    /// saves on a busy machine; 1 renders on the calling thread. The image is identical
    /// for every value.
    pub threads: usize,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            lighting_scale: 1.0,
            shadows: true,
            threads: 0,
        }
    }
}

/// One rendered view: colour, depth and instance ids of the same pixels.
#[derive(Debug, Clone)]
pub struct Frame {
    /// sRGB colour.
    pub rgb: RgbImage,
    /// Z-depth in metres, 0 for background.
    pub depth: DepthImage,
    /// Instance ids (see [`super::InstanceMap`]).
    pub seg: SegImage,
    /// Problems with the view that still gave an image.
    pub warnings: Vec<RenderWarning>,
}

/// Screen rectangle of a solid, pixel indices `[x0, x1) × [y0, y1)`.
#[derive(Debug, Clone, Copy)]
struct Rect {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

/// What each worker writes: one band of tile rows in all three buffers.
struct Band<'a> {
    y0: usize,
    rgb: &'a mut [u8],
    depth: &'a mut [f32],
    seg: &'a mut [u16],
}

/// Everything a worker reads.
struct Setup<'a> {
    items: &'a [Item],
    world: &'a World,
    rects: Vec<(u16, Rect)>,
    width: usize,
    eye: Vector3<f64>,
    /// Ray direction of pixel (0, 0)'s centre, and its change per pixel along x and y.
    base: Vector3<f64>,
    step_x: Vector3<f64>,
    step_y: Vector3<f64>,
    intensity: f32,
    shadows: bool,
}

impl World {
    /// Render the world from `camera`. Errors for parameters that cannot give an image;
    /// warnings (in the frame) for views that probably are not what was meant.
    pub fn render(
        &self,
        camera: &PinholeCamera,
        options: &RenderOptions,
    ) -> Result<Frame, RenderError> {
        camera.validate()?;
        let scale = options.lighting_scale;
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(RenderError::Lighting { scale });
        }
        let (width, height) = (camera.width as usize, camera.height as usize);
        let mut warnings = Vec::new();
        for id in self.instances_containing(camera.eye.coords) {
            warnings.push(RenderWarning::CameraInside {
                what: self.label(id),
            });
        }

        let f = camera.focal_px();
        let r = camera.rotation.matrix();
        let (cx, cy) = (0.5 * width as f64, 0.5 * height as f64);
        let step_x = r.column(0) / f;
        let step_y = r.column(1) / f;
        let base = r.column(2) + step_x * (0.5 - cx) + step_y * (0.5 - cy);
        let setup = Setup {
            items: &self.items,
            world: self,
            rects: screen_rects(&self.items, camera),
            width,
            eye: camera.eye.coords,
            base,
            step_x,
            step_y,
            intensity: exposed(self.intensity * scale) as f32,
            shadows: options.shadows,
        };

        let mut rgb = vec![0u8; width * height * 3];
        let mut depth = vec![0f32; width * height];
        let mut seg = vec![0u16; width * height];
        let bands: Vec<Band> = rgb
            .chunks_mut(TILE * width * 3)
            .zip(depth.chunks_mut(TILE * width))
            .zip(seg.chunks_mut(TILE * width))
            .enumerate()
            .map(|(i, ((rgb, depth), seg))| Band {
                y0: i * TILE,
                rgb,
                depth,
                seg,
            })
            .collect();
        let threads = match options.threads {
            0 if width * height < SMALL_IMAGE => 1,
            0 => std::thread::available_parallelism().map_or(1, |n| n.get().min(8)),
            n => n,
        }
        .min(bands.len());
        if threads <= 1 {
            for band in bands {
                setup.band(band);
            }
        } else {
            // Deal bands round-robin: neighbouring bands cost about the same, so each
            // worker gets a fair share of the busy middle of the image.
            let mut shares: Vec<Vec<Band>> = (0..threads).map(|_| Vec::new()).collect();
            for (i, band) in bands.into_iter().enumerate() {
                shares[i % threads].push(band);
            }
            let setup = &setup;
            std::thread::scope(|s| {
                for share in shares {
                    s.spawn(move || {
                        for band in share {
                            setup.band(band);
                        }
                    });
                }
            });
        }

        if seg.iter().all(|&id| id == SEG_BACKGROUND) {
            warnings.push(RenderWarning::LooksAtNothing);
        }
        let (w, h) = (camera.width, camera.height);
        Ok(Frame {
            rgb: RgbImage {
                width: w,
                height: h,
                data: rgb,
            },
            depth: DepthImage {
                width: w,
                height: h,
                data: depth,
            },
            seg: SegImage {
                width: w,
                height: h,
                data: seg,
            },
            warnings,
        })
    }

    /// A human label for a segmentation id, for warnings.
    fn label(&self, id: u16) -> String {
        use super::world::InstanceKind;
        match self.instances.get(id).map(|e| &e.kind) {
            Some(InstanceKind::Table) => "the table".into(),
            Some(InstanceKind::Robot) => "the robot".into(),
            Some(InstanceKind::Object { object, .. }) => format!("object `{object}`"),
            _ => "nothing".into(),
        }
    }
}

/// Project each solid's bounding box; solids entirely behind the camera or off the image
/// are dropped, solids straddling the camera plane cover the whole image.
fn screen_rects(items: &[Item], camera: &PinholeCamera) -> Vec<(u16, Rect)> {
    let inv = camera.rotation.inverse();
    let f = camera.focal_px();
    let (w, h) = (camera.width as f64, camera.height as f64);
    let full = Rect {
        x0: 0,
        y0: 0,
        x1: camera.width as i32,
        y1: camera.height as i32,
    };
    let mut out = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        let corners = item
            .solid
            .bound_corners()
            .map(|c| inv * (c - camera.eye.coords));
        let behind = corners.iter().filter(|c| c.z <= 1e-6).count();
        if behind == 8 {
            continue;
        }
        let rect = if behind > 0 {
            full
        } else {
            let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
            for c in &corners {
                let u = f * c.x / c.z + 0.5 * w;
                let v = f * c.y / c.z + 0.5 * h;
                (u0, v0, u1, v1) = (u0.min(u), v0.min(v), u1.max(u), v1.max(v));
            }
            Rect {
                x0: u0.floor().clamp(0.0, w) as i32,
                y0: v0.floor().clamp(0.0, h) as i32,
                x1: u1.ceil().clamp(0.0, w) as i32,
                y1: v1.ceil().clamp(0.0, h) as i32,
            }
        };
        if rect.x0 < rect.x1 && rect.y0 < rect.y1 {
            out.push((i as u16, rect));
        }
    }
    out
}

impl Setup<'_> {
    /// The four planes through the eye and the edges of the pixels `x0..x1` × `y0..y1`,
    /// as inward unit normals and offsets: a solid shows in the block only if, for each,
    /// its support along the normal reaches the offset.
    fn block_planes(
        &self,
        (x0, x1, y0, y1): (usize, usize, usize, usize),
    ) -> [(Vector3<f64>, f64); 4] {
        // Rays through the block's corners (pixel edges, half a pixel off the centres).
        let ray = |x: f64, y: f64| self.base + self.step_x * (x - 0.5) + self.step_y * (y - 0.5);
        let (x0, x1, y0, y1) = (x0 as f64, x1 as f64, y0 as f64, y1 as f64);
        let corners = [ray(x0, y0), ray(x1, y0), ray(x1, y1), ray(x0, y1)];
        let middle: Vector3<f64> = corners.iter().sum();
        std::array::from_fn(|k| {
            let normal = corners[k].cross(&corners[(k + 1) % 4]);
            let n = normal.norm();
            if n == 0.0 {
                // A degenerate block culls nothing.
                return (Vector3::zeros(), f64::NEG_INFINITY);
            }
            // Inward: towards the block's middle ray.
            let inward = if normal.dot(&middle) < 0.0 {
                -normal
            } else {
                normal
            } / n;
            (inward, inward.dot(&self.eye))
        })
    }

    /// Render one band of tile rows.
    fn band(&self, band: Band) {
        let rows = band.depth.len() / self.width;
        let mut candidates: Vec<(u16, Rect)> = Vec::with_capacity(self.rects.len());
        for tx0 in (0..self.width).step_by(TILE) {
            let tx1 = (tx0 + TILE).min(self.width);
            let (ty0, ty1) = (band.y0, band.y0 + rows);
            let planes = self.block_planes((tx0, tx1, ty0, ty1));
            candidates.clear();
            candidates.extend(self.rects.iter().copied().filter(|(i, r)| {
                (r.x0 as usize) < tx1
                    && (r.x1 as usize) > tx0
                    && (r.y0 as usize) < ty1
                    && (r.y1 as usize) > ty0
                    // The rectangle bounds the solid's box; the block's frustum tests the
                    // solid itself (tighter for slanted capsules and cylinders, and the
                    // only test for solids straddling the camera plane, whose rectangle is
                    // the whole image).
                    && planes
                        .iter()
                        .all(|(n, d)| self.items[*i as usize].solid.support(*n) >= *d)
            }));
            for y in ty0..ty1 {
                let row_dir = self.base + self.step_y * y as f64;
                for x in tx0..tx1 {
                    let dir = row_dir + self.step_x * x as f64;
                    let i = (y - band.y0) * self.width + x;
                    let (colour, depth, id) = self.pixel(x as i32, y as i32, dir, &candidates);
                    band.rgb[i * 3..i * 3 + 3].copy_from_slice(&colour);
                    band.depth[i] = depth;
                    band.seg[i] = id;
                }
            }
        }
    }

    /// Trace one pixel: colour, z-depth, instance id.
    #[inline]
    fn pixel(
        &self,
        x: i32,
        y: i32,
        dir: Vector3<f64>,
        candidates: &[(u16, Rect)],
    ) -> ([u8; 3], f32, u16) {
        let ray = Ray {
            origin: self.eye,
            dir,
        };
        let mut best_t = f64::INFINITY;
        let mut best: Option<(usize, Vector3<f64>)> = None;
        for &(i, r) in candidates {
            if x < r.x0 || x >= r.x1 || y < r.y0 || y >= r.y1 {
                continue;
            }
            if let Some(hit) = self.items[i as usize].solid.intersect(&ray, best_t) {
                best_t = hit.t;
                best = Some((i as usize, hit.normal));
            }
        }
        let Some((i, normal)) = best else {
            return (
                encode(background(dir), self.intensity),
                DepthImage::NO_HIT,
                SEG_BACKGROUND,
            );
        };
        let item = &self.items[i];
        let p = self.eye + dir * best_t;
        let albedo = match item.material {
            Material::Plain(c) => c,
            Material::Table { origin, square } => table_albedo(p, normal, origin, square),
        };
        let l = light_dir();
        let mut lambert = normal.dot(&l).max(0.0) as f32;
        if lambert > 0.0 && self.shadows && self.world.shadow_grid.occluded(self.items, p, normal) {
            lambert = 0.0;
        }
        let shade = AMBIENT + DIFFUSE * lambert;
        let lit = albedo.map(|c| c * shade);
        // `best_t` is the z-depth because `dir` has unit component along the optical axis.
        (encode(lit, self.intensity), best_t as f32, item.instance)
    }
}

/// The table's colour at `p`: checkerboard on top, plain darker sides.
fn table_albedo(p: Vector3<f64>, normal: Vector3<f64>, origin: [f64; 2], square: f64) -> [f32; 3] {
    if normal.z < 0.5 {
        return [0.30, 0.22, 0.14];
    }
    let i = ((p.x - origin[0]) / square).floor() as i64;
    let j = ((p.y - origin[1]) / square).floor() as i64;
    if (i + j).rem_euclid(2) == 0 {
        [0.60, 0.46, 0.30]
    } else {
        [0.48, 0.36, 0.23]
    }
}

/// The room around the table as a function of the ray direction alone (it is infinitely
/// far, so it turns with the camera but a shift does not move it): a wall above the
/// horizon with a soft vertical gradient and panels every 15° of azimuth, so a rotation
/// about any axis is visible, and a darker floor below it.
fn background(dir: Vector3<f64>) -> [f32; 3] {
    let n = dir.norm();
    let e = (dir.z / n) as f32;
    if e >= 0.0 {
        let t = e.min(1.0);
        let mut c = [0.55 + 0.25 * t, 0.58 + 0.26 * t, 0.62 + 0.28 * t];
        let az = dir.y.atan2(dir.x).to_degrees();
        if (az / 15.0).floor() as i64 % 2 == 0 {
            c = c.map(|v| v * 0.92);
        }
        c
    } else {
        let t = (-e).min(1.0);
        [0.26 - 0.08 * t, 0.25 - 0.08 * t, 0.24 - 0.08 * t]
    }
}

/// Share of a lighting change the camera's auto-exposure takes back. A camera meters the
/// scene and shortens or lengthens its exposure, but not all the way (and not instantly),
/// so a twentyfold light still looks brighter, and harder to see in, without burning out:
/// the image follows the intensity to the power `1 − AUTO_EXPOSURE`, ×20 light renders like
/// ×2.1 and 1/20 like ×0.47, the default (1) unchanged.
pub const AUTO_EXPOSURE: f64 = 0.75;

/// The intensity the image is exposed at for a scene lit at `intensity`
/// ([`AUTO_EXPOSURE`]).
pub fn exposed(intensity: f64) -> f64 {
    intensity.max(0.0).powf(1.0 - AUTO_EXPOSURE)
}

/// Linear colour × intensity → 8-bit sRGB.
#[inline]
fn encode(linear: [f32; 3], intensity: f32) -> [u8; 3] {
    let lut = srgb_lut();
    linear.map(|c| {
        let x = (c * intensity).clamp(0.0, 1.0);
        lut[(x * (LUT_SIZE - 1) as f32 + 0.5) as usize]
    })
}

const LUT_SIZE: usize = 4096;

/// The sRGB transfer curve sampled at 4096 linear levels: a `powf` per channel would cost
/// more than the ray cast. Computed once; pure, so it is not shared mutable state.
fn srgb_lut() -> &'static [u8; LUT_SIZE] {
    static LUT: OnceLock<[u8; LUT_SIZE]> = OnceLock::new();
    LUT.get_or_init(|| {
        let mut t = [0u8; LUT_SIZE];
        for (i, v) in t.iter_mut().enumerate() {
            let x = i as f64 / (LUT_SIZE - 1) as f64;
            let s = if x <= 0.003_130_8 {
                12.92 * x
            } else {
                1.055 * x.powf(1.0 / 2.4) - 0.055
            };
            *v = (s * 255.0).round() as u8;
        }
        t
    })
}
