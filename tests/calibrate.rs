//! AprilTag calibration on images rendered from known camera poses: the recovered pose's
//! accuracy, rotated and occluded tags, the error cases, a round trip through fusion with the
//! written file, and calibration from a rosbag2 bag written by the `rosbags` library.
//!
//! Images are 1280 x 720 with a D455-like colour camera (fx = fy = 640, 90 degrees across),
//! rendered with 4 x 4 rays per pixel, blur sigma 0.7 px and noise sigma 2 grey levels; the tag is
//! tag36h11 id 0 with a 16 cm black square, its cells from the library's own table.

use std::path::{Path, PathBuf};
use std::process::Command;

use dagdiff::calib::apriltag::{Family, FamilyKind};
use dagdiff::calib::calibrate::{calibrate, CalibError, Calibration, CalibrationParams, CameraInput, Frame};
use dagdiff::calib::camera::Intrinsics;
use dagdiff::calib::render::{Occluder, RenderParams, TagScene};
use dagdiff::calib::setup::{to_pose, TagSetup};
use dagdiff::calib::Extrinsics;
use dagdiff::cloud::fusion::{fuse, FusionSetup};
use dagdiff::cloud::index::PointIndex;
use dagdiff::config::Config;
use dagdiff::geometry::Pose;
use dagdiff::objects::library::{build, objects_in, Split};
use dagdiff::sim::capture::{capture, look_at_optical_pose, CaptureParams, CaptureScene};
use nalgebra::{Point3, UnitQuaternion, Vector3};

mod common;
use common::venv_python;

fn manifest(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(file)
}

fn colour_intrinsics() -> Intrinsics {
    Intrinsics::pinhole(1280, 720, 640.0, 640.0, 639.5, 359.5)
}

fn shipped_setup() -> TagSetup {
    TagSetup::load(&manifest("config/tag_pose.yaml")).expect("shipped tag-pose file")
}

/// `world <- image` of a camera whose depth optical frame is at `world_from_depth`.
fn image_pose(setup: &TagSetup, camera: &str, world_from_depth: &Pose) -> Pose {
    world_from_depth * to_pose(&setup.cameras[camera].depth_to_image).inverse()
}

/// `frames` renders of tag `id` seen from `world_from_image` (noise seeds differ).
fn render_frames(
    setup: &TagSetup,
    id: u32,
    world_from_image: &Pose,
    frames: usize,
    occluders: &[Occluder],
    seed: u64,
) -> Vec<Frame> {
    let bitmap = Family::new(FamilyKind::Tag36h11)
        .bitmap(id)
        .expect("id in family");
    let scene = TagScene {
        bitmap: &bitmap,
        size: setup.tag.size,
    };
    let camera_from_tag = world_from_image.inverse() * setup.world_from_tag();
    (0..frames)
        .map(|i| Frame {
            origin: format!("render {seed}/{i}"),
            image: scene.render(
                &colour_intrinsics(),
                &camera_from_tag,
                &RenderParams {
                    seed: seed * 100 + i as u64,
                    occluders: occluders.to_vec(),
                    ..RenderParams::default()
                },
            ),
        })
        .collect()
}

fn input(name: &str, frames: Vec<Frame>) -> CameraInput {
    CameraInput {
        name: name.into(),
        intrinsics: colour_intrinsics(),
        intrinsics_origin: "test intrinsics".into(),
        frames,
    }
}

/// A setup with one camera, `camera1`, whose images are its depth frame (identity).
fn one_camera_setup() -> TagSetup {
    let mut setup = shipped_setup();
    setup.cameras.retain(|name, _| name == "camera1");
    setup
}

/// (position error m, rotation error deg) of `got` against `truth`.
/// One camera's input calibrated with the default settings (the file names only label messages).
fn calibrate_with_defaults(setup: &TagSetup, input: CameraInput, what: &str) -> Calibration {
    calibrate(
        setup,
        "tag_pose.yaml",
        &[input],
        &CalibrationParams::default(),
        "out.yaml",
    )
    .expect(what)
}

fn pose_error(got: &Pose, truth: &Pose) -> (f64, f64) {
    (
        (got.translation.vector - truth.translation.vector).norm(),
        got.rotation.angle_to(&truth.rotation).to_degrees(),
    )
}

/// A camera 1 m from the tag centre, `elevation` degrees above the table, at `azimuth`.
fn camera_at_1m(azimuth_deg: f64, elevation_deg: f64) -> Pose {
    let (a, e) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
    let position = Point3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin());
    look_at_optical_pose(position, Point3::origin()).expect("level camera")
}

#[test]
fn pose_from_rendered_images_at_1m_is_within_2mm_and_0_2deg() {
    let setup = one_camera_setup();
    let mut worst = (0.0f64, 0.0f64);
    for (view, (azimuth, elevation)) in [(30.0, 50.0), (100.0, 40.0), (215.0, 60.0), (300.0, 35.0)]
        .iter()
        .enumerate()
    {
        let world_from_depth = camera_at_1m(*azimuth, *elevation);
        let frames = render_frames(
            &setup,
            0,
            &image_pose(&setup, "camera1", &world_from_depth),
            5,
            &[],
            view as u64,
        );
        let cal = calibrate_with_defaults(&setup, input("camera1", frames), "calibration");
        let c = &cal.cameras[0];
        let (dt, dr) = pose_error(&c.world_from_depth, &world_from_depth);
        eprintln!(
            "view azimuth {azimuth} elevation {elevation}: {} frames, RMS {:.3} px, position error {:.2} mm, rotation error {:.3} deg",
            c.counts.used,
            c.rms_px,
            dt * 1e3,
            dr
        );
        assert_eq!(c.counts.used, 5);
        worst = (worst.0.max(dt), worst.1.max(dr));
    }
    assert!(
        worst.0 < 0.002 && worst.1 < 0.2,
        "worst error {:.2} mm, {:.3} deg",
        worst.0 * 1e3,
        worst.1
    );
}

#[test]
fn distorted_images_calibrate_through_their_plumb_bob_model() {
    use dagdiff::calib::camera::Distortion;
    let setup = one_camera_setup();
    // D455-like colour-lens distortion (mild barrel), the tag off the image centre.
    let lens = Intrinsics {
        distortion: Distortion::PlumbBob([-0.055, 0.065, 0.0003, -0.0006, -0.02]),
        ..colour_intrinsics()
    };
    let world_from_depth =
        look_at_optical_pose(Point3::new(0.6, 0.5, 0.6), Point3::new(-0.35, -0.3, 0.0)).unwrap();
    let world_from_image = image_pose(&setup, "camera1", &world_from_depth);
    let bitmap = Family::new(FamilyKind::Tag36h11).bitmap(0).unwrap();
    let scene = TagScene {
        bitmap: &bitmap,
        size: setup.tag.size,
    };
    let camera_from_tag = world_from_image.inverse() * setup.world_from_tag();
    let frames: Vec<Frame> = (0..3)
        .map(|i| Frame {
            origin: format!("distorted {i}"),
            image: scene.render(
                &lens,
                &camera_from_tag,
                &RenderParams {
                    seed: 300 + i,
                    ..RenderParams::default()
                },
            ),
        })
        .collect();
    let run = |k: &Intrinsics| {
        let input = CameraInput {
            intrinsics: k.clone(),
            ..input("camera1", frames.clone())
        };
        let cal = calibrate_with_defaults(&setup, input, "calibration");
        let (dt, dr) = pose_error(&cal.cameras[0].world_from_depth, &world_from_depth);
        (dt, dr, cal.cameras[0].rms_px)
    };
    let (dt, dr, rms) = run(&lens);
    let (dt0, dr0, rms0) = run(&colour_intrinsics());
    eprintln!(
        "distorted images: with the lens model {:.2} mm, {:.3} deg, RMS {:.3} px; ignoring it {:.2} mm, {:.3} deg, RMS {:.3} px",
        dt * 1e3,
        dr,
        rms,
        dt0 * 1e3,
        dr0,
        rms0
    );
    assert!(dt < 0.002 && dr < 0.2, "{dt} m {dr} deg");
    // Ignoring the distortion moves the camera by millimetres while the corner RMS hardly
    // changes: four corners cannot tell a wrong lens model from a slightly different pose.
    assert!(dt0 > 2.0 * dt, "ignoring the lens model: {dt0} m");
}

#[test]
fn a_rotated_and_partly_occluded_tag_is_still_found() {
    let mut setup = one_camera_setup();
    // The tag turned 35 degrees on the table.
    let turned = Pose::from_parts(
        Vector3::new(0.02, -0.01, 0.0).into(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 35f64.to_radians()),
    );
    let q = turned.rotation.quaternion();
    setup.tag.pose.translation = [0.02, -0.01, 0.0];
    setup.tag.pose.rotation = [q.i, q.j, q.k, q.w];
    let world_from_depth = camera_at_1m(70.0, 45.0);
    let world_from_image = image_pose(&setup, "camera1", &world_from_depth);
    // Two occluders, drawn as tag-plane rectangles projected into the image: a dark strip (a
    // cable) over the white ring along a third of the tag's bottom edge, and a dark blob over
    // about two of the data cells. Neither touches the black border: the detector fits its quad
    // to the border's four edges (a strip over half the border's width was still detected, but
    // the fitted edge moved and the camera came out 25 mm and 1.4 degrees off at a corner RMS of
    // 0.39 px), and it corrects at most 2 bits.
    let camera_from_tag = world_from_image.inverse() * setup.world_from_tag();
    let project = |x: f64, y: f64| {
        colour_intrinsics()
            .project(&(camera_from_tag * Point3::new(x, y, 0.0)).coords)
            .unwrap()
    };
    let rect = |x0: f64, y0: f64, x1: f64, y1: f64, value: f64| Occluder {
        polygon: vec![project(x0, y0), project(x1, y0), project(x1, y1), project(x0, y1)],
        value,
    };
    let occluders = [
        // The black square spans +-0.08 m, its border ring is 0.02 m wide, the white ring
        // reaches +-0.1 m.
        rect(-0.03, -0.115, 0.03, -0.0835, 60.0),
        rect(0.0, 0.0, 0.03, 0.025, 45.0),
    ];
    let frames = render_frames(&setup, 0, &world_from_image, 3, &occluders, 7);
    frames[0]
        .image
        .write_png(&std::env::temp_dir().join("dagdiff_occluded_tag.png"))
        .unwrap();
    let cal = calibrate_with_defaults(
        &setup,
        input("camera1", frames),
        "calibration with the occluded tag",
    );
    let c = &cal.cameras[0];
    let (dt, dr) = pose_error(&c.world_from_depth, &world_from_depth);
    eprintln!(
        "rotated 35 deg, occluded: {} of 3 frames, RMS {:.3} px, position error {:.2} mm, rotation error {:.3} deg",
        c.counts.used,
        c.rms_px,
        dt * 1e3,
        dr
    );
    assert_eq!(c.counts.used, 3);
    assert!(dt < 0.003 && dr < 0.3, "{dt} m {dr} deg");
}

#[test]
fn a_missing_tag_is_an_error_naming_the_camera_and_frames() {
    let setup = one_camera_setup();
    // The camera looks away from the tag: every frame shows only the table texture.
    let away = look_at_optical_pose(Point3::new(0.8, 0.6, 0.8), Point3::new(2.0, 1.8, 0.0)).unwrap();
    let frames = render_frames(&setup, 0, &away, 2, &[], 3);
    let err = calibrate(
        &setup,
        "tag_pose.yaml",
        &[input("camera1", frames)],
        &CalibrationParams::default(),
        "out.yaml",
    )
    .unwrap_err();
    assert!(matches!(err, CalibError::TagNotFound { frames: 2, .. }), "{err}");
    let text = err.to_string();
    assert!(
        text.contains("camera1") && text.contains("tag36h11") && text.contains("render 3/0"),
        "{text}"
    );
}

#[test]
fn a_wrong_tag_id_is_an_error_naming_the_ids_seen() {
    let setup = one_camera_setup();
    let world_from_depth = camera_at_1m(45.0, 50.0);
    let frames = render_frames(
        &setup,
        5,
        &image_pose(&setup, "camera1", &world_from_depth),
        2,
        &[],
        4,
    );
    let err = calibrate(
        &setup,
        "tag_pose.yaml",
        &[input("camera1", frames)],
        &CalibrationParams::default(),
        "out.yaml",
    )
    .unwrap_err();
    match &err {
        CalibError::WrongTagId { expected, found, .. } => {
            assert_eq!((*expected, found.as_slice()), (0, &[5][..]))
        }
        other => panic!("expected WrongTagId, got {other}"),
    }
    assert!(err.to_string().contains("tag_pose.yaml"), "{err}");
}

#[test]
fn frames_without_the_tag_with_other_ids_large_errors_or_off_poses_are_dropped_and_counted() {
    let setup = one_camera_setup();
    let world_from_depth = camera_at_1m(60.0, 45.0);
    let world_from_image = image_pose(&setup, "camera1", &world_from_depth);
    let mut frames = render_frames(&setup, 0, &world_from_image, 3, &[], 8);
    let away = look_at_optical_pose(Point3::new(0.8, 0.6, 0.8), Point3::new(2.0, 1.8, 0.0)).unwrap();
    frames.extend(render_frames(&setup, 0, &away, 1, &[], 9));
    frames.extend(render_frames(&setup, 5, &world_from_image, 1, &[], 10));
    // A frame from a lens other than the one declared (fy 50 % longer): no pose of a pinhole
    // camera with the declared intrinsics fits its corners (RMS 2.8 px; with fy 25 % longer it
    // was 0.88 px, under the 1 px per-frame limit, and only the consistency check caught it).
    let bitmap = Family::new(FamilyKind::Tag36h11).bitmap(0).unwrap();
    let scene = TagScene {
        bitmap: &bitmap,
        size: setup.tag.size,
    };
    let stretched = Intrinsics::pinhole(1280, 720, 640.0, 960.0, 639.5, 359.5);
    let camera_from_tag = world_from_image.inverse() * setup.world_from_tag();
    frames.push(Frame {
        origin: "stretched".into(),
        image: scene.render(&stretched, &camera_from_tag, &RenderParams::default()),
    });
    // A frame after the camera was bumped 3 cm sideways.
    let bumped = Pose::from_parts(
        (world_from_image.translation.vector + world_from_image.rotation * Vector3::new(0.03, 0.0, 0.0))
            .into(),
        world_from_image.rotation,
    );
    frames.extend(render_frames(&setup, 0, &bumped, 1, &[], 11));
    let cal = calibrate_with_defaults(
        &setup,
        input("camera1", frames),
        "calibration from the good frames",
    );
    let n = &cal.cameras[0].counts;
    eprintln!("{n:?} kept frames' RMS {:?}", cal.cameras[0].frame_rms_px);
    assert_eq!(
        (
            n.total,
            n.used,
            n.no_tag,
            n.wrong_id,
            n.large_error,
            n.inconsistent
        ),
        (7, 3, 1, 1, 1, 1)
    );
    let (dt, dr) = pose_error(&cal.cameras[0].world_from_depth, &world_from_depth);
    assert!(dt < 0.002 && dr < 0.2, "{dt} m {dr} deg");
}

/// Writes each camera's frames as PNGs and its intrinsics as camera_info YAML under `dir`;
/// returns the CLI arguments.
fn write_inputs(dir: &Path, cameras: &[(&str, Vec<Frame>)]) -> Vec<String> {
    let mut args = Vec::new();
    for (name, frames) in cameras {
        let info = dir.join(format!("{name}.yaml"));
        std::fs::write(&info, colour_intrinsics().to_yaml(name)).unwrap();
        args.push("--camera-info".into());
        args.push(format!("{name}={}", info.display()));
        for (i, f) in frames.iter().enumerate() {
            let png = dir.join(format!("{name}_{i}.png"));
            f.image.write_png(&png).unwrap();
            args.push("--image".into());
            args.push(format!("{name}={}", png.display()));
        }
    }
    args
}

fn dagdiff(args: &[String]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dagdiff"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run dagdiff")
}

#[test]
fn cli_refuses_to_write_when_the_reprojection_error_is_above_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let setup = shipped_setup();
    let world_from_depth = camera_at_1m(45.0, 50.0);
    let frames = render_frames(
        &setup,
        0,
        &image_pose(&setup, "camera1", &world_from_depth),
        1,
        &[],
        5,
    );
    let out = dir.path().join("extrinsics.yaml");
    let mut args = vec![
        "calibrate".to_string(),
        "--tag-pose".into(),
        "config/tag_pose.yaml".into(),
    ];
    args.extend(write_inputs(dir.path(), &[("camera1", frames)]));
    args.extend([
        "--out".into(),
        out.display().to_string(),
        "--max-rms".into(),
        "0.0001".into(),
    ]);
    let run = dagdiff(&args);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "{stderr}");
    assert!(
        stderr.contains("camera1") && stderr.contains("--max-rms") && stderr.contains("not written"),
        "{stderr}"
    );
    assert!(!out.exists());
    // Missing intrinsics: an image without --camera-info.
    let png = dir.path().join("camera1_0.png");
    let run = dagdiff(&[
        "calibrate".into(),
        "--image".into(),
        format!("camera1={}", png.display()),
        "--out".into(),
        out.display().to_string(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        !run.status.success() && stderr.contains("no intrinsics") && stderr.contains("--camera-info"),
        "{stderr}"
    );
}

/// Mean and largest distance from each point of `a` to its nearest point of `b`.
fn cloud_distance(a: &[Point3<f64>], b: &[Point3<f64>]) -> (f64, f64) {
    let index = PointIndex::new(b);
    let d: Vec<f64> = a.iter().map(|p| index.nearest(p).1).collect();
    (
        d.iter().sum::<f64>() / d.len() as f64,
        d.iter().cloned().fold(0.0, f64::max),
    )
}

#[test]
fn round_trip_calibrate_both_cameras_then_fuse_matches_the_true_extrinsics() {
    let dir = tempfile::tempdir().unwrap();
    let setup = shipped_setup();
    let truth = Extrinsics::load(&manifest("config/extrinsics.yaml")).unwrap();
    let mut cameras = Vec::new();
    for (i, (name, cam)) in truth.cameras.iter().enumerate() {
        let frames = render_frames(
            &setup,
            0,
            &image_pose(&setup, name, &cam.pose()),
            5,
            &[],
            20 + i as u64,
        );
        cameras.push((name.as_str(), frames));
    }
    let out = dir.path().join("extrinsics.yaml");
    let mut args = vec![
        "calibrate".to_string(),
        "--tag-pose".into(),
        "config/tag_pose.yaml".into(),
    ];
    args.extend(write_inputs(dir.path(), &cameras));
    args.extend(["--out".into(), out.display().to_string()]);
    let run = dagdiff(&args);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    eprint!("{stdout}");
    assert!(
        stdout.contains("camera1: 5 of 5 frames used") && stdout.contains("wrote"),
        "{stdout}"
    );
    eprint!("{}", std::fs::read_to_string(&out).unwrap());
    // The node's own loader reads the written file unchanged.
    let calibrated = Extrinsics::load(&out).expect("written extrinsics load");
    assert_eq!(calibrated.world_frame, "world");
    for (name, cam) in &truth.cameras {
        let got = &calibrated.cameras[name];
        assert_eq!(got.frame_id, cam.frame_id);
        assert!(got.calibrated_at.is_some());
        let (dt, dr) = pose_error(&got.pose(), &cam.pose());
        eprintln!(
            "{name}: RMS {:.3} px, position error {:.2} mm, rotation error {:.3} deg ({:.2} m from the tag)",
            got.reprojection_rms_px,
            dt * 1e3,
            dr,
            cam.pose().translation.vector.norm()
        );
        assert!(dt < 0.006 && dr < 0.3, "{name}: {dt} m {dr} deg");
        // The printed static_transform_publisher line puts the camera's link where the file
        // puts its optical frame, through realsense's link -> optical rotation.
        let link = format!("--child-frame-id {}", name.to_string() + "_link");
        let line = stdout
            .lines()
            .find(|l| l.starts_with("ros2 run tf2_ros static_transform_publisher") && l.ends_with(&link))
            .unwrap_or_else(|| panic!("no static_transform_publisher line for {name}: {stdout}"));
        let words: Vec<&str> = line.split_whitespace().collect();
        let arg = |flag: &str| -> f64 {
            let i = words.iter().position(|w| *w == flag).unwrap();
            words[i + 1].parse().unwrap()
        };
        let printed = dagdiff::geometry::pose_from_xyz_quat(
            [arg("--x"), arg("--y"), arg("--z")],
            [arg("--qx"), arg("--qy"), arg("--qz"), arg("--qw")],
        )
        .unwrap();
        assert!(line.contains("--frame-id world "), "{line}");
        let optical = printed * dagdiff::ros::tf::link_from_optical();
        let (dt, dr) = pose_error(&optical, &got.pose());
        assert!(
            dt < 1e-6 && dr < 1e-5,
            "{name}: printed transform off by {dt} m, {dr} deg"
        );
    }

    // Fuse simulated captures of one object with the true and with the calibrated extrinsics.
    let (family, seed) = objects_in(Split::Test, 1)
        .into_iter()
        .find(|(f, _)| *f == "tote_box")
        .unwrap();
    let mesh = build(family, seed).unwrap().mesh;
    let scene = CaptureScene::new(&mesh).unwrap();
    let cfg = CaptureParams {
        decimation: 2,
        ..CaptureParams::default()
    };
    let shots: Vec<_> = truth
        .cameras
        .values()
        .enumerate()
        .map(|(i, c)| capture(&scene, &c.pose(), &cfg, 40 + i as u64).unwrap())
        .collect();
    let mut fusion = FusionSetup::from_config(&Config::load(&manifest("config/dagdiff.yaml")).unwrap());
    for refine in [false, true] {
        fusion.fusion.refine = refine;
        let with = |ext: &Extrinsics| {
            let cams: Vec<_> = ext.cameras.values().collect();
            fuse(
                &[(&shots[0].points, cams[0]), (&shots[1].points, cams[1])],
                &fusion,
            )
            .expect("fusion")
        };
        let (a, b) = (with(&truth), with(&calibrated));
        let (mean, max) = cloud_distance(&b.cloud.points, &a.cloud.points);
        let (mean_back, max_back) = cloud_distance(&a.cloud.points, &b.cloud.points);
        let (true_mesh, true_p95) = surface_distance(&mesh, &a.cloud.points);
        let (cal_mesh, cal_p95) = surface_distance(&mesh, &b.cloud.points);
        eprintln!(
            "fusion (ICP {}): {} points with true extrinsics, {} with calibrated; calibrated to true: mean {:.2} mm, max {:.2} mm; true to calibrated: mean {:.2} mm, max {:.2} mm; to the mesh: true {:.2} mm mean ({:.2} p95), calibrated {:.2} mm mean ({:.2} p95)",
            if refine { "on" } else { "off" },
            a.cloud.len(),
            b.cloud.len(),
            mean * 1e3,
            max * 1e3,
            mean_back * 1e3,
            max_back * 1e3,
            true_mesh * 1e3,
            true_p95 * 1e3,
            cal_mesh * 1e3,
            cal_p95 * 1e3
        );
        assert!(
            cal_mesh < true_mesh + 0.001,
            "calibrated cloud {cal_mesh} m from the mesh, true {true_mesh} m"
        );
        assert!(
            mean < 0.003 && mean_back < 0.003,
            "mean distances {mean} {mean_back}"
        );
        let ratio = b.cloud.len() as f64 / a.cloud.len() as f64;
        assert!(
            (0.9..1.1).contains(&ratio),
            "point counts {} vs {}",
            b.cloud.len(),
            a.cloud.len()
        );
    }
}

/// Mean and 95th percentile distance from `points` to the surface of `mesh`.
fn surface_distance(mesh: &dagdiff::objects::Mesh, points: &[Point3<f64>]) -> (f64, f64) {
    use parry3d::math::Vector as GlamVector;
    use parry3d::query::PointQuery;
    let vertices = mesh
        .vertices
        .iter()
        .map(|p| GlamVector::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    let trimesh = parry3d::shape::TriMesh::new(vertices, mesh.triangles.clone()).expect("mesh");
    let mut d: Vec<f64> = points
        .iter()
        .map(|p| {
            trimesh.distance_to_local_point(GlamVector::new(p.x as f32, p.y as f32, p.z as f32), false) as f64
        })
        .collect();
    d.sort_by(f64::total_cmp);
    (
        d.iter().sum::<f64>() / d.len() as f64,
        d[(0.95 * (d.len() - 1) as f64).round() as usize],
    )
}

#[test]
fn calibrate_from_a_rosbags_bag_with_images_and_camera_info_for_two_cameras() {
    let dir = tempfile::tempdir().unwrap();
    let setup = shipped_setup();
    let truth = Extrinsics::load(&manifest("config/extrinsics.yaml")).unwrap();
    // Frames as raw grey files plus a spec for the fixture script; camera1 goes in as mono8,
    // camera2 as rgb8.
    let mut spec = Vec::new();
    for (i, (name, cam)) in truth.cameras.iter().enumerate() {
        let (image_topic, info_topic) = setup.topics(name).unwrap();
        let frames = render_frames(
            &setup,
            0,
            &image_pose(&setup, name, &cam.pose()),
            3,
            &[],
            60 + i as u64,
        );
        let mut files = Vec::new();
        for (j, f) in frames.iter().enumerate() {
            let raw = dir.path().join(format!("{name}_{j}.gray"));
            std::fs::write(&raw, &f.image.pixels).unwrap();
            files.push(raw.display().to_string());
        }
        let k = colour_intrinsics();
        spec.push(serde_json::json!({
            "image_topic": image_topic,
            "info_topic": info_topic,
            "frame_id": format!("{name}_color_optical_frame"),
            "encoding": if i == 0 { "mono8" } else { "rgb8" },
            "width": k.width,
            "height": k.height,
            "k": [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
            "frames": files,
        }));
    }
    let spec_file = dir.path().join("spec.json");
    std::fs::write(&spec_file, serde_json::to_string(&spec).unwrap()).unwrap();
    let bag = dir.path().join("calib_bag");
    let made = Command::new(venv_python())
        .arg(manifest("tests/fixtures/calib_bag.py"))
        .arg(&bag)
        .arg("--spec")
        .arg(&spec_file)
        .output()
        .unwrap();
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));

    let out = dir.path().join("extrinsics.yaml");
    let run = dagdiff(&[
        "calibrate".into(),
        "--bag".into(),
        bag.display().to_string(),
        "--tag-pose".into(),
        "config/tag_pose.yaml".into(),
        "--out".into(),
        out.display().to_string(),
    ]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    eprint!("{stdout}");
    assert!(
        stdout.contains("camera1: 3 of 3") && stdout.contains("camera2: 3 of 3"),
        "{stdout}"
    );
    let calibrated = Extrinsics::load(&out).unwrap();
    for (name, cam) in &truth.cameras {
        let (dt, dr) = pose_error(&calibrated.cameras[name].pose(), &cam.pose());
        eprintln!(
            "bag {name}: position error {:.2} mm, rotation error {:.3} deg",
            dt * 1e3,
            dr
        );
        assert!(dt < 0.006 && dr < 0.3, "{name}: {dt} m {dr} deg");
    }
    // A bag without the camera-info topic names the topic and the field.
    let mut other = setup.clone();
    other.cameras.get_mut("camera2").unwrap().camera_info_topic = Some("/camera2/nothing".into());
    let err = dagdiff::calib::calibrate::inputs_from_bag(&bag, &other)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("/camera2/nothing") && err.contains("cameras.camera2.camera_info_topic"),
        "{err}"
    );
}
