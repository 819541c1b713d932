//! Small renders of fixed scenes compared with committed reference PNGs, by a pixel
//! tolerance rather than bytes (`VLAMOTOR_UPDATE_RENDERS=1` rewrites the references).

mod render_support;

use render_support::{check_reference, put_into_scene, put_on_scene};
use vlamotor::render::{
    CameraPerturbation, CameraView, PinholeCamera, RenderOptions, RgbImage, World, WristMount,
};

fn world_with_arm(scene: &vlamotor::scene::Scene) -> World {
    World::new(scene, Some(&render_support::panda_ready())).unwrap()
}

fn render(world: &World, camera: &PinholeCamera) -> vlamotor::render::Frame {
    world.render(camera, &RenderOptions::default()).unwrap()
}

/// The segmentation as its palette PNG decodes, so ids compare as colours.
fn seg_as_rgb(world: &World, frame: &vlamotor::render::Frame) -> RgbImage {
    RgbImage::from_png(&frame.seg.to_png(&world.instances().palette()).unwrap()).unwrap()
}

#[test]
fn front_view_with_arm() {
    let scene = put_on_scene();
    let world = world_with_arm(&scene);
    let camera = PinholeCamera::view(CameraView::Front, &scene, 64, 48).unwrap();
    let frame = render(&world, &camera);
    assert!(frame.warnings.is_empty(), "{:?}", frame.warnings);
    check_reference("put_on_front", &frame.rgb);
    check_reference("put_on_front_seg", &seg_as_rgb(&world, &frame));
}

#[test]
fn top_and_side_views() {
    let scene = put_into_scene();
    let world = world_with_arm(&scene);
    for (name, view) in [
        ("put_into_top", CameraView::Top),
        ("put_into_side", CameraView::Side),
    ] {
        let camera = PinholeCamera::view(view, &scene, 64, 48).unwrap();
        check_reference(name, &render(&world, &camera).rgb);
    }
}

#[test]
fn perturbed_and_dim_view() {
    let scene = put_on_scene();
    let world = world_with_arm(&scene);
    let camera = PinholeCamera::view(CameraView::Front, &scene, 64, 48)
        .unwrap()
        .perturbed(&CameraPerturbation {
            shift: [0.05, -0.03, 0.02],
            rotation_deg: [4.0, -3.0, 5.0],
        })
        .unwrap();
    let frame = world
        .render(
            &camera,
            &RenderOptions {
                lighting_scale: 0.3,
                ..RenderOptions::default()
            },
        )
        .unwrap();
    check_reference("put_on_perturbed", &frame.rgb);
}

#[test]
fn wrist_view() {
    let scene = put_on_scene();
    let world = world_with_arm(&scene);
    let camera = PinholeCamera::wrist(
        &render_support::ready_hand(),
        &WristMount::panda_default(64, 48),
    )
    .unwrap();
    check_reference("put_on_wrist", &render(&world, &camera).rgb);
}

/// The README image (`docs/render_put_on.png`), kept in step with the renderer.
#[test]
fn readme_image() {
    let scene = put_on_scene();
    let world = world_with_arm(&scene);
    let camera =
        PinholeCamera::look_at([1.25, 0.45, 0.85], [0.3, -0.02, 0.28], 50.0, 320, 240).unwrap();
    let frame = render(&world, &camera);
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/render_put_on.png");
    if std::env::var_os("VLAMOTOR_UPDATE_RENDERS").is_some_and(|v| v == "1") {
        vlamotor::fsio::write_atomic(&path, &frame.rgb.to_png().unwrap()).unwrap();
    }
    let reference = RgbImage::from_png(&std::fs::read(&path).unwrap()).unwrap();
    let differing = vlamotor::render::differing_fraction(&frame.rgb, &reference, 8);
    assert!(
        differing <= 0.01,
        "docs/render_put_on.png is stale ({differing})"
    );
}

/// Large previews of every view for a person to look at:
/// `cargo test --test render_snapshots -- --ignored previews` writes them to the temp dir.
#[test]
#[ignore]
fn previews() {
    let scene = put_on_scene();
    let world = world_with_arm(&scene);
    let mut cameras: Vec<(&str, PinholeCamera)> = [
        ("front", CameraView::Front),
        ("top", CameraView::Top),
        ("side", CameraView::Side),
    ]
    .into_iter()
    .map(|(n, v)| (n, PinholeCamera::view(v, &scene, 320, 240).unwrap()))
    .collect();
    cameras.push((
        "wrist",
        PinholeCamera::wrist(
            &render_support::ready_hand(),
            &WristMount::panda_default(320, 240),
        )
        .unwrap(),
    ));
    let frames: Vec<_> = cameras
        .iter()
        .map(|(n, c)| (*n, render(&world, c)))
        .collect();
    let dir = std::env::temp_dir();
    for (name, frame) in &frames {
        let path = dir.join(format!("vlamotor-preview-{name}.png"));
        vlamotor::fsio::write_atomic(&path, &frame.rgb.to_png().unwrap()).unwrap();
    }
    let sheet = vlamotor::render::contact_sheet(
        &frames.iter().map(|(n, f)| (&f.rgb, *n)).collect::<Vec<_>>(),
        &vlamotor::render::SheetOptions {
            scale: 2,
            ..Default::default()
        },
    )
    .unwrap();
    let path = dir.join("vlamotor-preview-sheet.png");
    vlamotor::fsio::write_atomic(&path, &sheet.to_png().unwrap()).unwrap();
}
