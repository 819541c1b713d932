//! What the images mean: depth in metres, ids of objects, how perturbations move and
//! brighten the picture, warnings and errors for bad views, determinism.

mod render_support;

use nalgebra::{Point3, Vector3};
use render_support::{put_into_scene, put_on_scene};
use vlamotor::render::{
    CameraPerturbation, CameraView, Frame, ObjectPose, PinholeCamera, RenderError, RenderOptions,
    RenderWarning, SEG_BACKGROUND, SEG_ROBOT, SEG_TABLE, SheetOptions, World, WristMount,
    contact_sheet,
};
use vlamotor::scene::Scene;

fn empty_scene() -> Scene {
    let mut scene = put_on_scene();
    scene.objects.clear();
    scene
}

fn render(world: &World, camera: &PinholeCamera) -> Frame {
    world.render(camera, &RenderOptions::default()).unwrap()
}

#[test]
fn depth_of_the_table_seen_from_straight_above_is_one_metre() {
    let world = World::new(&empty_scene(), None).unwrap();
    let camera = PinholeCamera::look_at([0.35, 0.0, 1.0], [0.35, 0.0, 0.0], 60.0, 64, 48).unwrap();
    let frame = render(&world, &camera);
    let mut table = 0;
    for y in 0..48 {
        for x in 0..64 {
            assert_eq!(frame.seg.at(x, y), SEG_TABLE, "the table fills the view");
            let d = frame.depth.at(x, y);
            assert!((d - 1.0).abs() < 1e-3, "pixel ({x}, {y}) has depth {d}");
            table += 1;
        }
    }
    assert_eq!(table, 64 * 48);
    // The corner ray is ~37° off axis: its length is 1.25 m, but z-depth stays 1 m.
    let d = camera.ray_dir(0.5, 0.5);
    assert!(d.norm() > 1.2);
}

#[test]
fn depth_of_a_slanted_view_is_z_depth() {
    let world = World::new(&empty_scene(), None).unwrap();
    let camera = PinholeCamera::look_at([1.1, 0.3, 0.6], [0.3, -0.1, 0.0], 55.0, 80, 60).unwrap();
    let frame = render(&world, &camera);
    let forward = camera.rotation * Vector3::z();
    let mut checked = 0;
    for y in 0..60 {
        for x in 0..80 {
            if frame.seg.at(x, y) != SEG_TABLE {
                continue;
            }
            let dir = camera.ray_dir(x as f64 + 0.5, y as f64 + 0.5);
            let t = -camera.eye.z / dir.z;
            let hit = camera.eye + dir * t;
            if hit.z.abs() > 1e-9 || (hit.x - 0.35).abs() > 0.64 || hit.y.abs() > 0.79 {
                continue; // a side face of the slab, not the top plane
            }
            let expected = (hit - camera.eye).dot(&forward);
            let d = f64::from(frame.depth.at(x, y));
            assert!((d - expected).abs() < 1e-3, "({x}, {y}): {d} vs {expected}");
            checked += 1;
        }
    }
    assert!(checked > 2000, "{checked}");
    // Background: id 0 and depth 0 together.
    for (id, d) in frame.seg.data.iter().zip(&frame.depth.data) {
        assert_eq!(*id == SEG_BACKGROUND, *d == 0.0);
    }
}

#[test]
fn object_centres_carry_their_ids() {
    for scene in [put_on_scene(), put_into_scene()] {
        let world = World::new(&scene, Some(&render_support::panda_ready())).unwrap();
        for view in [CameraView::Front, CameraView::Top, CameraView::Side] {
            let camera = PinholeCamera::view(view, &scene, 224, 224).unwrap();
            let frame = render(&world, &camera);
            for object in &scene.objects {
                let id = world.instances().id_of(&object.id).unwrap();
                let (u, v, _) = camera.project(&Point3::from(object.pose.position)).unwrap();
                let found = frame.seg.at(u as u32, v as u32);
                // The arm may hide an object from some views; it must not be anything else.
                assert!(
                    found == id || found == SEG_ROBOT,
                    "{view:?}: {} at ({u:.1}, {v:.1}) shows id {found}, expected {id}",
                    object.id
                );
            }
        }
    }
    let scene = put_on_scene();
    let world = World::new(&scene, None).unwrap();
    assert_eq!(world.instances().id_of("coke_can"), Some(3));
    assert_eq!(world.instances().id_of("sponge"), Some(5));
    assert_eq!(world.instances().entries().len(), 6);
}

/// Centroid (u, v) of the pixels with `id`.
fn centroid(frame: &Frame, id: u16) -> (f64, f64) {
    let (mut su, mut sv, mut n) = (0.0, 0.0, 0.0);
    for y in 0..frame.seg.height {
        for x in 0..frame.seg.width {
            if frame.seg.at(x, y) == id {
                su += f64::from(x) + 0.5;
                sv += f64::from(y) + 0.5;
                n += 1.0;
            }
        }
    }
    assert!(n > 0.0, "id {id} is visible");
    (su / n, sv / n)
}

#[test]
fn camera_shift_moves_the_image_by_the_predicted_pixels() {
    let scene = put_on_scene();
    let world = World::new(&scene, None).unwrap();
    // Looking straight down, the can's top is a disc at one depth: its image translates rigidly.
    let base =
        PinholeCamera::look_at([0.45, 0.12, 0.8], [0.45, 0.12, 0.0], 60.0, 224, 224).unwrap();
    let shifted = base
        .perturbed(&CameraPerturbation {
            shift: [0.05, 0.0, 0.0],
            rotation_deg: [0.0; 3],
        })
        .unwrap();
    let can = world.instances().id_of("coke_can").unwrap();
    let (u0, v0) = centroid(&render(&world, &base), can);
    let (u1, v1) = centroid(&render(&world, &shifted), can);
    let depth = 0.8 - 0.122;
    let predicted = -base.focal_px() * 0.05 / depth;
    assert!(
        ((u1 - u0) - predicted).abs() < 0.5,
        "{} vs {predicted}",
        u1 - u0
    );
    assert!((v1 - v0).abs() < 0.5);

    // A pan of +5° about the camera's y axis turns the view right: the scene moves left by
    // f·tan 5° at the image centre.
    let panned = base
        .perturbed(&CameraPerturbation {
            shift: [0.0; 3],
            rotation_deg: [0.0, 5.0, 0.0],
        })
        .unwrap();
    let (u2, _) = centroid(&render(&world, &panned), can);
    let predicted = -base.focal_px() * 5f64.to_radians().tan();
    assert!(
        ((u2 - u0) - predicted).abs() < 1.5,
        "{} vs {predicted}",
        u2 - u0
    );
}

#[test]
fn background_turns_with_the_camera() {
    let scene = put_on_scene();
    let world = World::new(&scene, None).unwrap();
    let base = PinholeCamera::view(CameraView::Side, &scene, 64, 48).unwrap();
    let tilted = base
        .perturbed(&CameraPerturbation {
            shift: [0.0; 3],
            rotation_deg: [-5.0, 0.0, 0.0],
        })
        .unwrap();
    let a = render(&world, &base);
    let b = render(&world, &tilted);
    let top_row = |f: &Frame| f.rgb.data[..64 * 3].to_vec();
    assert_ne!(
        top_row(&a),
        top_row(&b),
        "the wall moves when the camera tilts"
    );
}

#[test]
fn lighting_scales_brightness() {
    let scene = put_on_scene();
    let world = World::new(&scene, None).unwrap();
    let camera = PinholeCamera::view(CameraView::Front, &scene, 96, 96).unwrap();
    let at = |scale| {
        world
            .render(
                &camera,
                &RenderOptions {
                    lighting_scale: scale,
                    ..RenderOptions::default()
                },
            )
            .unwrap()
    };
    let (normal, bright, dark) = (at(1.0), at(2.0), at(1.0 / 20.0));
    let mut brighter = 0;
    for i in 0..normal.rgb.data.len() {
        let (n, b, d) = (normal.rgb.data[i], bright.rgb.data[i], dark.rgb.data[i]);
        assert!(b >= n && d <= n, "lighting is monotonic");
        if n > 20 && n < 200 {
            assert!(b > n, "×2 brightens a lit, unsaturated channel ({n} → {b})");
            brighter += 1;
        }
        if n > 60 {
            // Auto-exposure leaves 1/20 of the light at 0.47 of the brightness, about
            // three quarters of the sRGB value.
            assert!(
                f64::from(d) < 0.8 * f64::from(n),
                "×1/20 darkens ({n} → {d})"
            );
        }
    }
    assert!(brighter > 1000);
    // Twenty times the light is brighter, but the camera's exposure keeps most of the
    // image short of white: the objects stay there to be seen.
    let glare = at(20.0);
    let near_white = |f: &vlamotor::render::Frame| {
        f.rgb
            .data
            .chunks(3)
            .filter(|p| p.iter().all(|&c| c >= 250))
            .count() as f64
            / (f.rgb.data.len() / 3) as f64
    };
    assert!(near_white(&glare) < 0.5, "{}", near_white(&glare));
    let mean = |f: &vlamotor::render::Frame| {
        f.rgb.data.iter().map(|&c| f64::from(c)).sum::<f64>() / f.rgb.data.len() as f64
    };
    assert!(mean(&glare) > mean(&bright) && mean(&dark) < mean(&normal));
    assert_eq!(normal.seg, bright.seg);
    assert_eq!(normal.depth, dark.depth);
}

#[test]
fn images_do_not_depend_on_the_thread_count() {
    let scene = put_into_scene();
    let world = World::new(&scene, Some(&render_support::panda_ready())).unwrap();
    let camera = PinholeCamera::view(CameraView::Front, &scene, 100, 70).unwrap();
    let with = |threads| {
        world
            .render(
                &camera,
                &RenderOptions {
                    threads,
                    ..RenderOptions::default()
                },
            )
            .unwrap()
    };
    let one = with(1);
    for n in [2, 3, 0] {
        let other = with(n);
        assert_eq!(one.rgb, other.rgb);
        assert_eq!(one.depth, other.depth);
        assert_eq!(one.seg, other.seg);
    }
}

#[test]
fn shadows_darken_the_table_behind_objects() {
    let scene = put_on_scene();
    let world = World::new(&scene, None).unwrap();
    let camera = PinholeCamera::view(CameraView::Top, &scene, 160, 160).unwrap();
    let lit = world
        .render(
            &camera,
            &RenderOptions {
                shadows: false,
                ..RenderOptions::default()
            },
        )
        .unwrap();
    let shadowed = render(&world, &camera);
    let darker = lit
        .rgb
        .data
        .iter()
        .zip(&shadowed.rgb.data)
        .filter(|(a, b)| b < a)
        .count();
    assert!(darker > 20, "the can casts a shadow ({darker})");
    assert_eq!(lit.seg, shadowed.seg);
}

#[test]
fn camera_inside_an_object_warns_and_still_renders() {
    let scene = put_on_scene();
    let world = World::new(&scene, None).unwrap();
    let camera = PinholeCamera::look_at([0.45, 0.12, 0.06], [0.0, 0.0, 0.0], 60.0, 32, 32).unwrap();
    let frame = render(&world, &camera);
    assert_eq!(
        frame.warnings,
        [RenderWarning::CameraInside {
            what: "object `coke_can`".into()
        }]
    );
    assert!(
        frame.seg.data.contains(&SEG_TABLE),
        "the rest of the scene is drawn"
    );
    assert!(frame.warnings[0].to_string().contains("coke_can"));
}

#[test]
fn camera_looking_at_nothing_warns() {
    let scene = put_on_scene();
    let world = World::new(&scene, None).unwrap();
    let camera = PinholeCamera::look_at([0.3, 0.0, 1.0], [0.3, 0.0, 3.0], 60.0, 32, 32).unwrap();
    let frame = render(&world, &camera);
    assert_eq!(frame.warnings, [RenderWarning::LooksAtNothing]);
    // The background is not black: the wall is drawn.
    assert!(frame.rgb.data.iter().all(|&c| c > 60));
}

#[test]
fn bad_parameters_are_errors_not_images() {
    let scene = put_on_scene();
    let world = World::new(&scene, None).unwrap();
    let mut camera = PinholeCamera::view(CameraView::Front, &scene, 32, 32).unwrap();
    camera.fov_y_deg = 200.0;
    assert!(matches!(
        world.render(&camera, &RenderOptions::default()),
        Err(RenderError::FieldOfView { .. })
    ));
    camera.fov_y_deg = 60.0;
    assert!(matches!(
        camera.clone().with_size(0, 10),
        Err(RenderError::EmptyImage { .. })
    ));
    assert!(matches!(
        camera.clone().with_size(10, 4097),
        Err(RenderError::ImageTooLarge { .. })
    ));
    let options = RenderOptions {
        lighting_scale: f64::NAN,
        ..RenderOptions::default()
    };
    assert!(matches!(
        world.render(&camera, &options),
        Err(RenderError::Lighting { .. })
    ));
    let mut bad = scene.clone();
    bad.objects[0].pose.position[0] = f64::NAN;
    assert!(matches!(
        World::new(&bad, None),
        Err(RenderError::BadGeometry { .. })
    ));
    let robot = vlamotor::render::RobotGeometry {
        capsules: vec![vlamotor::render::Capsule {
            a: [0.0; 3],
            b: [0.0, 0.0, 1.0],
            radius: -0.1,
        }],
        ..Default::default()
    };
    assert!(matches!(
        World::new(&scene, Some(&robot)),
        Err(RenderError::BadGeometry { .. })
    ));
}

#[test]
fn wrist_camera_sees_the_gripper_and_the_table() {
    let scene = put_on_scene();
    let world = World::new(&scene, Some(&render_support::panda_ready())).unwrap();
    let camera = PinholeCamera::wrist(
        &render_support::ready_hand(),
        &WristMount::panda_default(96, 96),
    )
    .unwrap();
    let frame = render(&world, &camera);
    let count = |id| frame.seg.data.iter().filter(|&&s| s == id).count();
    assert!(count(SEG_ROBOT) > 100, "the gripper is in view");
    assert!(count(SEG_TABLE) > 3000, "the table below is in view");
    // The robot is in the lower half of the image.
    let lower = frame.seg.data[48 * 96..]
        .iter()
        .filter(|&&s| s == SEG_ROBOT)
        .count();
    assert!(lower * 10 >= count(SEG_ROBOT) * 9);
}

#[test]
fn contact_sheet_of_rendered_frames() {
    let scene = put_on_scene();
    let world = World::new(&scene, Some(&render_support::panda_ready())).unwrap();
    let frames: Vec<Frame> = (0..5)
        .map(|k| {
            let camera = PinholeCamera::view(CameraView::Front, &scene, 64, 48)
                .unwrap()
                .perturbed(&CameraPerturbation {
                    shift: [0.0; 3],
                    rotation_deg: [0.0, k as f64, 0.0],
                })
                .unwrap();
            render(&world, &camera)
        })
        .collect();
    let captions: Vec<String> = (0..5).map(|k| format!("step {k}: pan {k} deg")).collect();
    let items: Vec<_> = frames
        .iter()
        .zip(&captions)
        .map(|(f, c)| (&f.rgb, c.as_str()))
        .collect();
    let sheet = contact_sheet(
        &items,
        &SheetOptions {
            columns: Some(3),
            ..SheetOptions::default()
        },
    )
    .unwrap();
    let (cell_w, cell_h) = (64 + 8, 48 + 2 * 9 + 8 + 2);
    assert_eq!((sheet.width, sheet.height), (3 * cell_w, 2 * cell_h));
    // Frame 4 (row 1, column 1) is copied unchanged.
    for y in 0..48 {
        for x in 0..64 {
            assert_eq!(
                sheet.pixel(cell_w + 4 + x, cell_h + 4 + y),
                frames[4].rgb.pixel(x, y)
            );
        }
    }
    // The sixth cell is empty.
    assert_eq!(sheet.pixel(2 * cell_w + 20, cell_h + 20), [255, 255, 255]);
}

mod never_panics {
    use super::*;
    use proptest::prelude::*;

    fn any_f64() -> impl Strategy<Value = f64> {
        prop_oneof![
            -3.0..3.0f64,
            Just(0.0),
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(1e300),
            Just(-1e-300)
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// Any camera a user can write gives an image or an error, never a panic.
        #[test]
        fn any_camera_renders_or_errs(
            eye in proptest::array::uniform3(any_f64()),
            target in proptest::array::uniform3(any_f64()),
            fov in prop_oneof![any_f64(), -10.0..200.0f64],
            width in 0u32..24, height in 0u32..24,
            shift in proptest::array::uniform3(any_f64()),
            rot in proptest::array::uniform3(prop_oneof![any_f64(), -400.0..400.0f64]),
            scale in any_f64(),
        ) {
            let scene = put_into_scene();
            let world = World::new(&scene, Some(&render_support::panda_ready())).unwrap();
            let camera = PinholeCamera::look_at(eye, target, fov, width, height)
                .and_then(|c| c.perturbed(&CameraPerturbation { shift, rotation_deg: rot }));
            if let Ok(camera) = camera {
                let options = RenderOptions { lighting_scale: scale, ..RenderOptions::default() };
                if let Ok(frame) = world.render(&camera, &options) {
                    prop_assert_eq!(frame.rgb.data.len(), (width * height * 3) as usize);
                    prop_assert!(frame.depth.data.iter().all(|d| *d >= 0.0 || d.is_nan()));
                }
            }
        }
    }
}

#[test]
fn a_posed_object_is_drawn_where_the_pose_says_tipped_over_included() {
    let scene = put_on_scene();
    let can = scene.object("coke_can").unwrap();
    let (radius, half_height) = (0.033, 0.061);
    let at = [0.55, 0.0, radius];
    // Lying on its side, axis along world y: a quarter turn about x.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let tipped = ObjectPose {
        id: can.id.clone(),
        position: at,
        rotation: [s, 0.0, 0.0, s],
    };
    let world = World::with_poses(&scene, None, std::slice::from_ref(&tipped)).unwrap();
    let camera =
        PinholeCamera::look_at([0.55, 0.0, 1.0], [0.55, 0.0, 0.0], 40.0, 128, 128).unwrap();
    let frame = render(&world, &camera);
    let id = world.instances().id_of("coke_can").unwrap();
    let pixel = |p: [f64; 3]| {
        let (u, v, _) = camera.project(&Point3::from(p)).unwrap();
        (u as u32, v as u32)
    };
    // Straight above the centre the top of the lying can is 2r above the table.
    let (u, v) = pixel(at);
    assert_eq!(frame.seg.at(u, v), id);
    let d = frame.depth.at(u, v);
    assert!(
        (f64::from(d) - (1.0 - 2.0 * radius)).abs() < 1e-3,
        "depth {d}"
    );
    // It reaches 5 cm along y (past its radius) but not 5 cm along x.
    let (u, v) = pixel([at[0], 0.05, 2.0 * radius]);
    assert_eq!(frame.seg.at(u, v), id, "along the lying axis");
    assert!(0.05 < half_height);
    let (u, v) = pixel([at[0] + 0.05, 0.0, 2.0 * radius]);
    assert_ne!(frame.seg.at(u, v), id, "across it");
    // Objects without a pose stay at the scene's start; a stray id or a zero quaternion is refused.
    let plate = scene.object("blue_plate").unwrap().pose.position;
    let (u, v) = pixel([plate[0], plate[1], plate[2]]);
    let plate_id = world.instances().id_of("blue_plate").unwrap();
    assert_eq!(frame.seg.at(u, v), plate_id);
    let stray = ObjectPose {
        id: "ghost".into(),
        ..tipped.clone()
    };
    assert!(matches!(
        World::with_poses(&scene, None, &[stray]),
        Err(RenderError::BadGeometry { .. })
    ));
    let zero = ObjectPose {
        rotation: [0.0; 4],
        ..tipped
    };
    assert!(matches!(
        World::with_poses(&scene, None, &[zero]),
        Err(RenderError::BadGeometry { .. })
    ));
}
