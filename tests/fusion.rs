//! Two simulated D455 captures of the library's test-split objects, fused: the fused cloud must
//! lie on the true surface, ICP must recover a realistic calibration error where the overlap
//! shows it and report (and fall back) where it does not, refuse an impossible one, the table
//! must be gone, and captures must survive a PointCloud2 round trip.

use std::path::Path;

use dagdiff::calib::{CameraExtrinsics, Extrinsics};
use dagdiff::cloud::fusion::{fuse, fuse_camera_files, FusionResult, FusionSetup};
use dagdiff::cloud::icp::IcpRejection;
use dagdiff::config::Config;
use dagdiff::eval::metrics::surface_centroid;
use dagdiff::eval::{object_cloud, CaptureObject};
use dagdiff::geometry::Pose;
use dagdiff::gripper::close_on_mesh;
use dagdiff::objects::library::{build, objects_in, Split};
use dagdiff::objects::Mesh;
use dagdiff::plan::{PlanReport, Planner, Sampler};
use dagdiff::quality::collision::{gripper_hits_mesh, grippers_collide, MeshShape};
use dagdiff::ros::pointcloud2::{decode_points, encode_points, Header};
use dagdiff::sim::capture::{
    capture, perturb_extrinsics, write_camera_captures, CaptureParams, CaptureScene, DepthCapture,
    ExtrinsicsError,
};
use dagdiff::verify::{bounding_box_centre, observed_centre};
use nalgebra::Point3;
use parry3d::math::Vector as GlamVector;
use parry3d::query::PointQuery;
use parry3d::shape::TriMesh;

fn manifest(file: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(file)
}

fn settings() -> FusionSetup {
    FusionSetup::from_config(&Config::load(&manifest("config/dagdiff.yaml")).expect("shipped config"))
}

fn cameras() -> (CameraExtrinsics, CameraExtrinsics) {
    cameras_from("config/extrinsics.yaml")
}

fn cameras_from(file: &str) -> (CameraExtrinsics, CameraExtrinsics) {
    let ext = Extrinsics::load(&manifest(file)).expect("shipped extrinsics");
    (ext.cameras["camera1"].clone(), ext.cameras["camera2"].clone())
}

/// `cfg` verifying for DG16M's load instead of the cell's: 6 kg under g = 10 at 60 N per contact,
/// no lift, payloads no pair reaches. For the questions these tests were measured on there.
fn at_dg16m_load(mut cfg: Config) -> Config {
    let v = &mut cfg.verification;
    (v.object_mass, v.gravity, v.lift_height, v.lift_time) = (6.0, 10.0, 0.0, 0.0);
    for arm in &mut cfg.arms {
        arm.gripper.grip_force = 60.0;
        arm.payload = 1e3;
    }
    cfg
}

/// Decimation 2 (424 x 240) keeps the tests quick; the benchmark runs full resolution.
fn capture_config() -> CaptureParams {
    CaptureParams {
        decimation: 2,
        ..CaptureParams::default()
    }
}

/// The test split of the object library, one object per family.
fn objects() -> Vec<(String, Mesh)> {
    objects_in(Split::Test, 1)
        .into_iter()
        .map(|(family, seed)| {
            let object = build(family, seed).expect("library object");
            (format!("{family}#{seed}"), object.mesh)
        })
        .collect()
}

fn object(family: &str) -> Mesh {
    let (_, seed) = objects_in(Split::Test, 1)
        .into_iter()
        .find(|(f, _)| *f == family)
        .expect("family in the test split");
    build(family, seed).expect("library object").mesh
}

fn shoot(mesh: &Mesh, poses: &[Pose], seed: u64) -> Vec<DepthCapture> {
    let scene = CaptureScene::new(mesh).expect("valid mesh");
    poses
        .iter()
        .enumerate()
        .map(|(i, pose)| capture(&scene, pose, &capture_config(), seed + i as u64).expect("capture"))
        .collect()
}

fn fuse_two(shots: &[DepthCapture], cam1: &CameraExtrinsics, cam2: &CameraExtrinsics) -> FusionResult {
    fuse(&[(&shots[0].points, cam1), (&shots[1].points, cam2)], &settings()).expect("fusion")
}

/// Mean and 95th percentile distance of the points from the mesh surface, m.
fn surface_distances(mesh: &Mesh, points: &[Point3<f64>]) -> (f64, f64, Vec<f64>) {
    let vertices = mesh
        .vertices
        .iter()
        .map(|p| GlamVector::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    let trimesh = TriMesh::new(vertices, mesh.triangles.clone()).expect("mesh");
    let mut d: Vec<f64> = points
        .iter()
        .map(|p| {
            trimesh.distance_to_local_point(GlamVector::new(p.x as f32, p.y as f32, p.z as f32), false) as f64
        })
        .collect();
    d.sort_by(f64::total_cmp);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let p95 = d[(0.95 * (d.len() - 1) as f64).round() as usize];
    (mean, p95, d)
}

/// Residual calibration error where it matters, at the object: how far `used * truth^-1` moves
/// the object's centre (the middle of its bounding box) (m), and its rotation (rad).
fn pose_error(used: &Pose, truth: &Pose, mesh: &Mesh) -> (f64, f64) {
    let e = used * truth.inverse();
    let (lo, hi) = mesh.vertices.iter().fold(
        (
            Point3::from([f64::INFINITY; 3]),
            Point3::from([f64::NEG_INFINITY; 3]),
        ),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    );
    let centre = nalgebra::center(&lo, &hi);
    ((e * centre - centre).norm(), e.rotation.angle())
}

/// What ICP made of a calibration error on camera2 over the test split.
#[derive(Debug, Default)]
struct Recovery {
    trials: usize,
    applied: usize,
    recovered: usize,
    /// Trials whose ICP ran every one of `fusion.icp.max_iterations`.
    full_runs: usize,
}

/// The measurement on the test split, for one camera layout and fusion setting: fused
/// clouds against the true mesh with exact extrinsics and with a 1.5 cm / 1.5 deg error on
/// camera2 (two error directions per object), and what ICP made of the error. Asserted: exact
/// extrinsics give a cloud on the surface; a correction ICP applies is never far off (the gates
/// catch the slides it cannot see) and its cloud is on the surface; a correction it does not
/// trust is reported and the extrinsics are used as given. Counted: corrections applied, and
/// errors recovered to 2 mm / 0.2 deg.
fn calibration_error_trials(layout: &str, settings: &FusionSetup) -> Recovery {
    let (cam1, cam2) = cameras_from(layout);
    let error = ExtrinsicsError {
        translation: 0.015,
        rotation: 1.5f64.to_radians(),
    };
    let fuse_two = |shots: &[DepthCapture], cam2: &CameraExtrinsics| {
        fuse(&[(&shots[0].points, &cam1), (&shots[1].points, cam2)], settings).expect("fusion")
    };
    let mut count = Recovery::default();
    let mut exact_means = Vec::new();
    for (k, (name, mesh)) in objects().iter().enumerate() {
        let shots = shoot(mesh, &[cam1.pose(), cam2.pose()], 10 * k as u64);

        let exact = fuse_two(&shots, &cam2);
        let (mean, p95, _) = surface_distances(mesh, &exact.cloud.points);
        println!(
            "{name:18} exact extrinsics: {:5} points, mean {:.2} mm, p95 {:.2} mm; ICP applied {} ({})",
            exact.cloud.len(),
            mean * 1e3,
            p95 * 1e3,
            exact.icp[0].applied,
            exact.icp[0]
                .rejection()
                .map_or("trusted".into(), ToString::to_string),
        );
        assert!(exact.cloud.len() > 300, "{name}: {} points", exact.cloud.len());
        assert!(mean < 0.003 && p95 < 0.008, "{name}: mean {mean} p95 {p95}");
        exact_means.push(mean);

        for trial in 0..2u64 {
            count.trials += 1;
            let wrong = perturb_extrinsics(&cam2, &error, 100 + 7 * k as u64 + trial);
            let fused = fuse_two(&shots, &wrong);
            let (mean, p95, _) = surface_distances(mesh, &fused.cloud.points);
            let report = &fused.icp[0];
            let (before_t, before_r) = pose_error(&wrong.pose(), &cam2.pose(), mesh);
            let (t, r) = pose_error(&report.camera_pose, &cam2.pose(), mesh);
            let (found_t, found_r) =
                pose_error(&(report.result.correction * wrong.pose()), &cam2.pose(), mesh);
            println!(
                "{name:18} error {:4.1} mm {:.2} deg at the object: mean {:5.2} mm p95 {:5.2} mm; ICP found {:4.1} mm {:.2} deg \
                 (fitness {:.2}, rmse {:.2} mm, constraint {:.4}, moved {:.1} mm, cost {:.4} -> {:.4}, {} iterations): {}",
                before_t * 1e3,
                before_r.to_degrees(),
                mean * 1e3,
                p95 * 1e3,
                found_t * 1e3,
                found_r.to_degrees(),
                report.result.fitness,
                report.result.rmse * 1e3,
                report.result.constraint,
                report.result.moved * 1e3,
                report.result.extrinsics_cost,
                report.result.cost,
                report.result.iterations,
                report.rejection().map_or("applied".into(), |e| format!("fallback: {e}")),
            );
            if report.result.iterations >= settings.fusion.icp.max_iterations {
                count.full_runs += 1;
            }
            if report.applied {
                count.applied += 1;
                assert!(
                    t < 0.006 && r < 0.5f64.to_radians(),
                    "{name}: a correction {:.1} mm / {:.2} deg off was trusted",
                    t * 1e3,
                    r.to_degrees()
                );
                assert!(
                    mean < 0.0035 && p95 < 0.009,
                    "{name}: mean {mean} p95 {p95} after ICP"
                );
                if t < 0.002 && r < 0.2f64.to_radians() {
                    count.recovered += 1;
                }
            } else {
                assert!(report.rejection().is_some(), "{name}");
                assert_eq!(
                    report.camera_pose,
                    wrong.pose(),
                    "{name}: the fallback is the extrinsics"
                );
            }
        }
    }
    println!(
        "{layout}: exact extrinsics: mean of means {:.2} mm; ICP applied on {} of {}, recovered the 1.5 cm / 1.5 deg \
         error to 2 mm / 0.2 deg on {} of {}; the others were reported and fell back",
        exact_means.iter().sum::<f64>() / exact_means.len() as f64 * 1e3,
        count.applied,
        count.trials,
        count.recovered,
        count.trials,
    );
    count
}

/// The shipped layout (both cameras beyond the +x/+y corner). Measured when this was written:
/// 16 of 24 recovered, all 16 applied; the 8 others (the monitor, drone frame, ironing board
/// and bar, twice each) fall back with a Degenerate report. Before the table's edge faces anchored ICP
/// (`fusion.table_top`), 13 of 24 (16 applied).
#[test]
fn test_split_fusion_with_and_without_calibration_error() {
    let recovery = calibration_error_trials("config/extrinsics.yaml", &settings());
    assert!(recovery.recovered >= 16, "{recovery:?}");
}

/// Cameras at opposite corners (config/extrinsics-opposite.yaml) share only horizontal planes;
/// camera2's view of the table's -x and -y edge faces, matched against the table as built, is
/// what fixes the slides and the yaw. Measured: 19 of 24 recovered, all 19 applied (ICP's source
/// thinned to exactly `fusion.icp_max_points`).
/// Against camera1's points alone, none (every trial Degenerate or worse).
#[test]
fn opposite_corners_recover_the_error_from_the_table_edges() {
    let anchored = calibration_error_trials("config/extrinsics-opposite.yaml", &settings());
    let mut unanchored_settings = settings();
    unanchored_settings.fusion.table_top.anchor = false;
    let unanchored = calibration_error_trials("config/extrinsics-opposite.yaml", &unanchored_settings);
    assert!(anchored.recovered >= 18, "{anchored:?}");
    assert!(unanchored.recovered <= 6, "{unanchored:?}");
}

/// Cameras 1 m from the object at opposite corners (config/extrinsics-near.yaml) see the table's
/// edge faces only edge-on: nothing fixes the slides, and ICP must say so and keep the
/// extrinsics rather than apply a correction it cannot check (`calibration_error_trials`
/// asserts that any correction it applies is right). Measured: none
/// of 24 applied; exact extrinsics gave clouds 0.86 mm from the mesh on average. ICP must also
/// see that it has nothing to go on and stop (`cloud::icp`'s check of the weakest direction)
/// rather than spend all its iterations: without that check 11 of the 24 trials ran all 40,
/// with it 1.
#[test]
fn near_corners_refuse_corrections_they_cannot_check() {
    let recovery = calibration_error_trials("config/extrinsics-near.yaml", &settings());
    assert_eq!(recovery.recovered, recovery.applied, "{recovery:?}");
    println!(
        "near corners: {} of {} trials ran every ICP iteration",
        recovery.full_runs, recovery.trials
    );
    assert!(recovery.full_runs <= 3, "{recovery:?}");
}

/// Cameras at opposite corners (config/extrinsics-opposite.yaml) with exact extrinsics.
/// Before the table's edge faces anchored ICP, the two views shared only the table top and the
/// objects' tops, and at full resolution ICP (before the cost-reduction gate) slid the exact
/// extrinsics by centimetres on the noise of the shared planes (tray 3.1 cm / 2.7 deg, saucepan
/// 1.1 cm / 4.1 deg in the eval), with fitness 0.77-0.84 and a constraint just over its gate,
/// for a cost drop of 0.004 or a rise. Asserted: no applied correction moves the object by more
/// than 3 mm / 0.3 deg; the rest fall back to the extrinsics and say why.
#[test]
fn opposite_cameras_with_exact_extrinsics_keep_them() {
    let (cam1, opposite) = cameras_from("config/extrinsics-opposite.yaml");
    // Full resolution, as the node gets it: the slides appeared there, not at decimation 2.
    let full = CaptureParams::default();
    let (mut applied, mut trials) = (0, 0);
    for family in ["tray", "saucepan", "drone_frame", "bucket"] {
        let mesh = object(family);
        let scene = CaptureScene::new(&mesh).expect("valid mesh");
        for seed in 0..3u64 {
            trials += 1;
            let shots: Vec<DepthCapture> = [cam1.pose(), opposite.pose()]
                .iter()
                .enumerate()
                .map(|(i, pose)| capture(&scene, pose, &full, 2 * seed + i as u64).expect("capture"))
                .collect();
            let fused = fuse_two(&shots, &cam1, &opposite);
            let report = &fused.icp[0];
            let (t, r) = pose_error(&report.camera_pose, &opposite.pose(), &mesh);
            let (found_t, found_r) = pose_error(
                &(report.result.correction * opposite.pose()),
                &opposite.pose(),
                &mesh,
            );
            println!(
                "{family:12} seed {seed}, opposite cameras, exact extrinsics: ICP found {:4.1} mm {:.2} deg, \
                 cost {:.4} -> {:.4}, constraint {:.4}, moved {:.1} mm; used pose off by {:.1} mm {:.2} deg: {}",
                found_t * 1e3,
                found_r.to_degrees(),
                report.result.extrinsics_cost,
                report.result.cost,
                report.result.constraint,
                report.result.moved * 1e3,
                t * 1e3,
                r.to_degrees(),
                report.rejection().map_or("applied".into(), |e| format!("fallback: {e}")),
            );
            if report.applied {
                applied += 1;
                assert!(
                    t < 0.003 && r < 0.3f64.to_radians(),
                    "{family} seed {seed}: a slide of {:.1} mm / {:.2} deg was trusted",
                    t * 1e3,
                    r.to_degrees()
                );
            } else {
                assert!(report.rejection().is_some(), "{family}");
                assert_eq!(
                    report.camera_pose,
                    opposite.pose(),
                    "{family}: the fallback is the extrinsics"
                );
            }
        }
    }
    println!("opposite cameras: ICP applied on {applied} of {trials}");
}

#[test]
fn an_error_icp_cannot_fix_is_detected_and_the_extrinsics_used() {
    let (cam1, cam2) = cameras();
    let mesh = object("crate");
    let shots = shoot(&mesh, &[cam1.pose(), cam2.pose()], 5);
    let far_off = perturb_extrinsics(
        &cam2,
        &ExtrinsicsError {
            translation: 0.20,
            rotation: 0.0,
        },
        9,
    );
    let fused = fuse_two(&shots, &cam1, &far_off);
    let report = &fused.icp[0];
    println!("20 cm error: {report:?}");
    assert!(!report.applied, "a 20 cm correction was trusted: {report:?}");
    assert!(report.rejection().is_some());
    assert_eq!(
        report.camera_pose,
        far_off.pose(),
        "the fallback is the extrinsics as given"
    );
}

#[test]
fn an_empty_overlap_is_reported_as_such() {
    let (cam1, _) = cameras();
    let mesh = object("tote_box");
    // The second camera looks straight down just beyond the table's -x edge, away from the
    // object and from the table edges camera1 sees: nothing it sees is in camera1's ICP set.
    let corner = CameraExtrinsics {
        frame_id: "corner_camera".into(),
        translation: [-0.9, -0.3, 0.5],
        rotation: [1.0, 0.0, 0.0, 0.0],
        ..cam1.clone()
    };
    let shots = shoot(&mesh, &[cam1.pose(), corner.pose()], 21);
    let mut unanchored = settings();
    unanchored.fusion.table_top.anchor = false;
    let fused = fuse(
        &[(&shots[0].points, &cam1), (&shots[1].points, &corner)],
        &unanchored,
    )
    .expect("fusion");
    let report = &fused.icp[0];
    assert!(!report.applied);
    assert!(
        matches!(report.rejection(), Some(IcpRejection::NoOverlap { .. })),
        "{report:?}"
    );
    // The object still comes out of the first camera alone.
    let (mean, _, _) = surface_distances(&mesh, &fused.cloud.points);
    assert!(fused.cloud.len() > 300 && mean < 0.003);
    // With the table's edges as a target the camera does overlap something, the -x edge face
    // below it, but one face fixes neither the slide along it nor the height: refused as such.
    let report = &fuse_two(&shots, &cam1, &corner).icp[0];
    assert!(!report.applied);
    assert!(
        matches!(report.rejection(), Some(IcpRejection::Degenerate { .. })),
        "{report:?}"
    );
}

#[test]
fn the_table_is_removed_and_normals_point_out() {
    let (cam1, cam2) = cameras();
    for (k, (name, mesh)) in objects().into_iter().enumerate() {
        let shots = shoot(&mesh, &[cam1.pose(), cam2.pose()], 40 + k as u64);
        let fused = fuse_two(&shots, &cam1, &cam2);
        let (_, _, distances) = surface_distances(&mesh, &fused.cloud.points);
        // No table point survives: nothing near the table's height lies more than 1 cm (four
        // sigma of the depth noise at 1.5 m) off the object.
        let stray = fused
            .cloud
            .points
            .iter()
            .zip(&distances)
            .filter(|(p, d)| p.z < 0.02 && **d > 0.01)
            .count();
        // Voxels where the object meets the table (a bar lying on it: a whole line of them)
        // mix both and may leave a few; a table left behind is thousands.
        assert!(
            stray * 25 <= fused.cloud.len(),
            "{name}: {stray} table points left of {}",
            fused.cloud.len()
        );
        for (normal, offset) in &fused.table_planes {
            assert!(
                normal.z > 0.999 && offset.abs() < 0.003,
                "{name}: table {normal:?} {offset}"
            );
        }
        // Outward normals: a camera that sees a point sees its outside, so each normal faces
        // at least one camera (up to half a degree past grazing: fusion orients by the
        // ICP-refined camera pose, which differs from the true one by a fraction of that).
        let origins = [cam1.pose(), cam2.pose()].map(|p| Point3::from(p.translation.vector));
        let facing = fused
            .cloud
            .points
            .iter()
            .zip(&fused.cloud.normals)
            .filter(|(p, n)| origins.iter().any(|o| n.dot(&(o - *p).normalize()) > -0.01))
            .count();
        assert_eq!(facing, fused.cloud.len(), "{name}");
        assert!(fused.cloud.normals.iter().all(|n| (n.norm() - 1.0).abs() < 1e-9));
        assert_eq!(fused.cloud.frame_id, "world");
    }
}

#[test]
fn captures_round_trip_through_pointcloud2() {
    let (cam1, _) = cameras();
    let mesh = object("stool");
    let shot = &shoot(&mesh, &[cam1.pose()], 3)[0];
    let header = Header {
        frame_id: cam1.frame_id.clone(),
        ..Header::default()
    };
    let msg = encode_points(&shot.points, header);
    assert_eq!(msg.width as usize, shot.points.len());
    let back = decode_points(&msg).expect("decodes");
    assert_eq!(back.len(), shot.points.len());
    for (a, b) in back.iter().zip(&shot.points) {
        // float32 on the wire: about 1e-7 relative.
        assert!((a - b).norm() < 1e-6 * b.coords.norm().max(1.0), "{a:?} vs {b:?}");
    }
    // And the PLY the CLI writes reads back to the same points exactly.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cam1.ply");
    shot.write_ply(&path).unwrap();
    let read = dagdiff::cloud::io::read_cloud(&path).unwrap();
    assert_eq!(read.points, shot.points);
    // The points are in the optical frame: in front of the camera.
    assert!(shot.points.iter().all(|p| p.z > 0.0));
}

#[test]
fn the_shipped_fusion_section_is_the_documented_default() {
    let cfg = Config::load(&manifest("config/dagdiff.yaml")).expect("shipped config");
    assert_eq!(cfg.fusion, dagdiff::config::FusionParams::default());
}

#[test]
fn written_captures_fuse_from_files_as_the_cli_does() {
    let ext = Extrinsics::load(&manifest("config/extrinsics.yaml")).unwrap();
    let cfg = Config::load(&manifest("config/dagdiff.yaml")).unwrap();
    let mesh = object("stool");
    let dir = tempfile::tempdir().unwrap();
    let error = ExtrinsicsError {
        translation: 0.01,
        rotation: 0.0,
    };
    let written = write_camera_captures(&mesh, &ext, dir.path(), &capture_config(), 7, &error).unwrap();
    assert_eq!(written.clouds.len(), 2);
    let used = Extrinsics::load(&written.extrinsics).unwrap();
    let shift =
        used.cameras["camera2"].pose().translation.vector - ext.cameras["camera2"].pose().translation.vector;
    assert!((shift.norm() - 0.01).abs() < 1e-9, "camera2 carries the error");
    assert_eq!(
        used.cameras["camera1"], ext.cameras["camera1"],
        "camera1 is the reference"
    );
    let fused = fuse_camera_files(&written.clouds, &used, &FusionSetup::from_config(&cfg)).unwrap();
    let (mean, _, _) = surface_distances(&mesh, &fused.cloud.points);
    assert!(
        fused.cloud.len() > 500 && mean < 0.006,
        "{} points, mean {mean}",
        fused.cloud.len()
    );
}
/// The centre of gravity a partial view gives, against the true mesh's surface centroid (the
/// wrench test's centre on the mesh), on the test split's full-resolution captures as
/// `dagdiff eval --capture` makes them: the visible cloud's centroid, the observed bounding
/// box's centre (xy extent, half the observed top's height), and the planner's estimate
/// (`observed_centre`: the xy extent's middle at the centroid's height). Asserted: the
/// planner's estimate is on average closer than the centroid.
#[test]
fn the_observed_footprint_centre_is_nearer_the_true_centre_than_the_centroid() {
    let ext = Extrinsics::load(&manifest("config/extrinsics.yaml")).unwrap();
    let cameras: Vec<Point3<f64>> = ext
        .cameras
        .values()
        .map(|c| Point3::from(c.pose().translation.vector))
        .collect();
    let cfg = Config::load(&manifest("config/dagdiff.yaml")).unwrap();
    let mut sums = [0.0; 3];
    let objects = objects_in(Split::Test, 1);
    for (k, (family, seed)) in objects.iter().enumerate() {
        let mesh = build(family, *seed).unwrap().mesh;
        let truth = surface_centroid(&mesh);
        let (cloud, _) = object_cloud(&mesh, &cfg, Some(&ext), 31 + k as u64, CaptureObject::Points).unwrap();
        let b = bounding_box_centre(&cloud.points);
        let top = cloud.points.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        let estimates = [
            cloud.centroid(),
            Point3::new(b.x, b.y, 0.5 * top),
            observed_centre(&cloud, Some(0.0), &cameras).0,
        ];
        let errors = estimates.map(|e| (e - truth).norm());
        println!(
            "{family:14} centroid {:5.1} mm, box centre {:5.1} mm, observed_centre {:5.1} mm",
            errors[0] * 1e3,
            errors[1] * 1e3,
            errors[2] * 1e3
        );
        for (s, e) in sums.iter_mut().zip(errors) {
            *s += e;
        }
    }
    let n = objects.len() as f64;
    println!(
        "mean over {} objects: centroid {:.1} mm, box centre {:.1} mm, observed_centre {:.1} mm",
        objects.len(),
        sums[0] / n * 1e3,
        sums[1] / n * 1e3,
        sums[2] / n * 1e3
    );
    assert!(
        sums[2] < sums[0],
        "observed_centre is no better than the centroid: {sums:?}"
    );
}

/// Planning from two simulated full-resolution captures (camera2 with a 1.5 cm / 1.5 deg
/// calibration error, fused as `dagdiff plan --extrinsics` does, planned with the cameras'
/// free space as `Planner::plan_observed`): every pair the planner reports must close on the
/// true mesh, pass the wrench test there with the mesh's own centre of gravity, and keep both
/// open grippers clear of the mesh and of each other. Objects may yield no pair: both cameras
/// see them from the +x/+y corner, grasps whose grippers reach into the unseen -x/-y sides are
/// rejected, and the grasps left on the seen side rarely make a pair that holds. When this was
/// written none of the 12 objects yielded a pair with these captures, and none with exact
/// extrinsics either (the tray: 113 + 54 single grasps, 4480 pairs tested, 13 passing, none
/// robust and reachable); `dagdiff eval --capture` (another noise seed) publishes one, on the
/// tray. So this test guards safety only: it cannot fail for want of pairs (issue 3).
#[test]
fn pairs_planned_from_two_captures_hold_on_the_true_mesh() {
    let ext = Extrinsics::load(&manifest("config/extrinsics.yaml")).unwrap();
    let cfg = Config::load(&manifest("config/dagdiff.yaml")).unwrap();
    assert!(
        cfg.fusion.free_space.check,
        "the shipped config checks free space"
    );
    let planner = Planner::new(cfg.clone(), true).unwrap();
    let error = ExtrinsicsError {
        translation: 0.015,
        rotation: 1.5f64.to_radians(),
    };
    let full = CaptureParams::default();
    let mut planned = Vec::new();
    for (family, seed) in objects_in(Split::Test, 1) {
        let mesh = build(family, seed).unwrap().mesh;
        let dir = tempfile::tempdir().unwrap();
        let written = write_camera_captures(&mesh, &ext, dir.path(), &full, 3, &error).unwrap();
        let used = Extrinsics::load(&written.extrinsics).unwrap();
        let fused = fuse_camera_files(&written.clouds, &used, &FusionSetup::from_config(&cfg)).unwrap();
        let cloud = &fused.cloud;
        let report = planner.plan_observed(cloud, fused.free_space.as_ref(), Sampler::Analytic);
        let shape = MeshShape::new(&mesh).unwrap();
        let centre = surface_centroid(&mesh);
        let mut loads = Vec::new();
        for (rank, pair) in report.pairs.iter().enumerate() {
            let mut contacts = Vec::new();
            for (k, arm) in pair.arms.iter().enumerate() {
                let g = &planner.grippers[k];
                let jaws = close_on_mesh(g, &arm.tcp, &shape).unwrap_or_else(|e| {
                    panic!("{family} #{rank}: {} does not close on the mesh: {e}", arm.arm)
                });
                contacts.extend(jaws.contacts);
                assert!(
                    !gripper_hits_mesh(g, &arm.tcp, g.max_opening(), &shape, 0.0),
                    "{family} #{rank}: the open {} gripper hits the mesh",
                    arm.arm
                );
            }
            let [ga, gb] = &planner.grippers;
            assert!(
                !grippers_collide(
                    ga,
                    &pair.arms[0].tcp,
                    ga.max_opening(),
                    gb,
                    &pair.arms[1].tcp,
                    gb.max_opening(),
                    0.0
                ),
                "{family} #{rank}: the grippers touch"
            );
            let outcome = planner.wrench.evaluate(&contacts, &centre);
            assert!(
                outcome.passed,
                "{family} #{rank}: fails the wrench test on the mesh: {outcome:?}"
            );
            loads.push(outcome.load_factor);
        }
        println!(
            "{family}: {} fused points, single grasps {:?}, {} pairs tested, {} passing, {} published; \
             on the mesh: load factors {:?}",
            cloud.len(),
            report.single_grasps,
            report.counts.tested,
            report.counts.passing,
            report.pairs.len(),
            loads
                .iter()
                .map(|l| (l * 100.0).round() / 100.0)
                .collect::<Vec<_>>()
        );
        if !report.pairs.is_empty() {
            planned.push(family);
        }
    }
    println!("objects with pairs: {planned:?}");
}

/// Two full-resolution captures of `mesh` from the cameras of `ext`, written with exact
/// extrinsics and fused as `dagdiff plan --extrinsics` does; ICP may move camera2 by no more
/// than noise (2 mm / 0.2 deg at the object).
fn fused_with_exact_extrinsics(
    family: &str,
    mesh: &Mesh,
    ext: &Extrinsics,
    cfg: &Config,
    noise_seed: u64,
) -> FusionResult {
    let exact = ExtrinsicsError {
        translation: 0.0,
        rotation: 0.0,
    };
    let dir = tempfile::tempdir().unwrap();
    let written = write_camera_captures(
        mesh,
        ext,
        dir.path(),
        &CaptureParams::default(),
        noise_seed,
        &exact,
    )
    .unwrap();
    let used = Extrinsics::load(&written.extrinsics).unwrap();
    let fused = fuse_camera_files(&written.clouds, &used, &FusionSetup::from_config(cfg)).unwrap();
    let (t, r) = pose_error(&fused.icp[0].camera_pose, &ext.cameras["camera2"].pose(), mesh);
    assert!(
        t < 0.002 && r < 0.2f64.to_radians(),
        "{family} (noise seed {noise_seed}): ICP moved exact extrinsics by {:.1} mm / {:.2} deg: {:?}",
        t * 1e3,
        r.to_degrees(),
        fused.icp[0]
    );
    fused
}

/// For each published pair: whether the contacts both grippers make on the mesh pass the wrench
/// test with the mesh's centre of gravity, and the load factor they hold (0 without four
/// contacts).
fn on_the_mesh(
    planner: &Planner,
    report: &PlanReport,
    shape: &MeshShape,
    centre: &Point3<f64>,
) -> Vec<(bool, f64)> {
    report
        .pairs
        .iter()
        .map(|pair| {
            let contacts: Vec<_> = pair
                .arms
                .iter()
                .enumerate()
                .flat_map(|(g, arm)| {
                    close_on_mesh(&planner.grippers[g], &arm.tcp, shape)
                        .map(|jaws| jaws.contacts.to_vec())
                        .unwrap_or_default()
                })
                .collect();
            if contacts.len() < 4 {
                (false, 0.0)
            } else {
                let outcome = planner.wrench.evaluate(&contacts, centre);
                (outcome.passed, outcome.load_factor)
            }
        })
        .collect()
}

/// Planning from two captures taken about 1 m from the object, from opposite corners
/// (config/extrinsics-near.yaml, exact extrinsics), as shipped: the depth noise is half that
/// of the 1.4 m layouts, and the stool's legs and rungs and the tray's walls are known well
/// enough to plan on. Three capture noise seeds; some pair planned on each object must hold on
/// the true mesh with its own centre of gravity, and at least three quarters of all the
/// published pairs must. Measured: tray 0, 1 and 1 published, all holding at 1.29
/// and 1.13 times the weight; stool 10, 10 and 10, all holding at 1.14-1.45. From this close
/// neither camera sees two of the table's edge faces, so ICP must keep the exact extrinsics.
#[test]
fn pairs_planned_from_near_cameras_mostly_hold_on_the_true_mesh() {
    let ext = Extrinsics::load(&manifest("config/extrinsics-near.yaml")).unwrap();
    let cfg = Config::load(&manifest("config/dagdiff.yaml")).unwrap();
    let planner = Planner::new(cfg.clone(), true).unwrap();
    let (mut published, mut holding) = ([0usize; 2], [0usize; 2]);
    for (k, family) in ["tray", "stool"].into_iter().enumerate() {
        let mesh = object(family);
        let shape = MeshShape::new(&mesh).unwrap();
        let centre = surface_centroid(&mesh);
        for noise_seed in 0..3u64 {
            let fused = fused_with_exact_extrinsics(family, &mesh, &ext, &cfg, noise_seed);
            let report = planner.plan_observed(&fused.cloud, fused.free_space.as_ref(), Sampler::Analytic);
            let outcomes = on_the_mesh(&planner, &report, &shape, &centre);
            println!(
                "{family} from near cameras (noise seed {noise_seed}): {} fused points, single grasps {:?}, \
                 {} pairs tested, {} published, {} holding; load factors on the mesh {:?}",
                fused.cloud.len(),
                report.single_grasps,
                report.counts.tested,
                outcomes.len(),
                outcomes.iter().filter(|o| o.0).count(),
                outcomes
                    .iter()
                    .map(|o| (o.1 * 100.0).round() / 100.0)
                    .collect::<Vec<_>>()
            );
            published[k] += outcomes.len();
            holding[k] += outcomes.iter().filter(|o| o.0).count();
        }
    }
    println!("published {published:?}, holding {holding:?} (tray, stool)");
    assert!(
        holding.iter().all(|&h| h > 0),
        "pairs holding on the mesh: {holding:?} of {published:?} (tray, stool)"
    );
    let (p, h): (usize, usize) = (published.iter().sum(), holding.iter().sum());
    assert!(4 * h >= 3 * p, "only {h} of {p} published pairs hold on the mesh");
}

/// Planning from two captures taken from opposite corners (config/extrinsics-opposite.yaml,
/// exact extrinsics, which ICP there may only nudge by noise), with the normals over 2 cm
/// (`fusion.normal_radius: 0.02`), four capture noise seeds: the tray's walls are seen from both
/// sides, and the tray must get pairs; every published pair is judged on the true mesh with
/// its own centre of gravity. With the jaw-fit sampler the tray gets 3 pairs, on one noise seed,
/// none holding there at DG16M's 6 kg (0.38-0.73 of it): the sampler that tried 1000 random
/// contacts got 4, 2 holding. Plans from captures are what the volumetric scene is to fix. The drone frame is the hard case: its 1.8 cm arms are
/// narrower than the normal radius, whose normals on their flanks come out facing the camera,
/// and no camera sees their undersides. The same clouds are planned as shipped, without the
/// contact-normal check (`fusion.contact_normals`) and without the seen-face check
/// (`fusion.free_space.face_angle`); the shipped build may not publish more pairs that fail on
/// the mesh than either, at DG16M's load, where these checks were set (at the cell's 0.5 kg
/// they publish more failing pairs than either ablation: 11 against 6 and 6). Measured (noise
/// seeds 0-3): as shipped tray 4 published, 2 holding;
/// without the face check tray 4 (2) and the drone frame's 10 (none holding, all from seed 0,
/// at 0.00-0.13 of the weight); without the contact-normal check tray 12 (4). The tray's
/// failures are wall pinches whose two grippers' line passes within millimetres of the centre
/// of gravity: their hold rests on lever arms below the clouds' noise.
#[test]
fn pairs_planned_from_opposite_cameras_hold_on_the_true_mesh() {
    let ext = Extrinsics::load(&manifest("config/extrinsics-opposite.yaml")).unwrap();
    let mut cfg = at_dg16m_load(Config::load(&manifest("config/dagdiff.yaml")).unwrap());
    assert!(
        cfg.fusion.contact_normals.check,
        "the shipped config checks contact normals"
    );
    cfg.fusion.normal_radius = 0.02;
    let checked = Planner::new(cfg.clone(), true).unwrap();
    let mut unchecked_cfg = cfg.clone();
    unchecked_cfg.fusion.contact_normals.check = false;
    let unchecked = Planner::new(unchecked_cfg, true).unwrap();
    let mut failing = [0usize; 3];
    let (mut tray_holding, mut tray_published) = (0, 0);
    for (family, noise_seed) in ["tray", "drone_frame"]
        .into_iter()
        .flat_map(|f| (0..4u64).map(move |s| (f, s)))
    {
        let mesh = object(family);
        // From here ICP can refine camera2 (the table's edge faces fix the slides): on exact
        // extrinsics what it may apply is noise-sized.
        let fused = fused_with_exact_extrinsics(family, &mesh, &ext, &cfg, noise_seed);
        let shape = MeshShape::new(&mesh).unwrap();
        let centre = surface_centroid(&mesh);
        let without_faces = fused.free_space.clone().map(|f| f.with_face_angle(None));
        let cases = [
            (&checked, fused.free_space.as_ref()),
            (&unchecked, fused.free_space.as_ref()),
            (&checked, without_faces.as_ref()),
        ];
        for (k, (planner, free_space)) in cases.into_iter().enumerate() {
            let report = planner.plan_observed(&fused.cloud, free_space, Sampler::Analytic);
            let outcomes = on_the_mesh(planner, &report, &shape, &centre);
            let holding = outcomes.iter().filter(|o| o.0).count();
            println!(
                "{family} from opposite cameras (noise seed {noise_seed}), {}: single grasps {:?}, \
                 {} pairs tested, {} published, {holding} holding; load factors on the mesh {:?}",
                [
                    "as shipped",
                    "without the contact-normal check",
                    "without the face check"
                ][k],
                report.single_grasps,
                report.counts.tested,
                report.pairs.len(),
                outcomes
                    .iter()
                    .map(|o| (o.1 * 100.0).round() / 100.0)
                    .collect::<Vec<_>>()
            );
            failing[k] += outcomes.len() - holding;
            if k == 0 && family == "tray" {
                tray_holding += holding;
                tray_published += outcomes.len();
            }
        }
    }
    println!(
        "pairs failing on the mesh: {failing:?} (as shipped, without the contact-normal check, \
         without the face check); tray pairs as shipped: {tray_published}, {tray_holding} holding"
    );
    assert!(tray_published > 0, "no tray pair from opposite cameras");
    assert!(
        failing[0] <= failing[1].min(failing[2]),
        "pairs failing on the mesh: {} as shipped, {} without the contact-normal check, {} without the face check",
        failing[0],
        failing[1],
        failing[2]
    );
}
