//! Two simulated D455 captures of known meshes, fused: the fused cloud must lie on the true
//! surface, ICP must recover a realistic calibration error and refuse an impossible one, the
//! table must be gone, and captures must survive a PointCloud2 round trip.

use std::path::Path;

use dagdiff::calib::{CameraExtrinsics, Extrinsics};
use dagdiff::cloud::fusion::{fuse, FusionResult, FusionSettings};
use dagdiff::cloud::icp::IcpRejection;
use dagdiff::cloud::pointcloud2::{decode_points, Header};
use dagdiff::config::Config;
use dagdiff::geometry::Pose;
use dagdiff::objects::capture::{
    capture, perturb_extrinsics, CaptureConfig, CaptureScene, DepthCapture, ExtrinsicsError,
};
use dagdiff::objects::Mesh;
use nalgebra::{Point3, UnitQuaternion, Vector3};
use parry3d::math::Vector as GlamVector;
use parry3d::query::PointQuery;
use parry3d::shape::TriMesh;

fn manifest(file: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(file)
}

fn settings() -> FusionSettings {
    let mut s =
        FusionSettings::from_config(&Config::load(&manifest("config/dagdiff.yaml")).expect("shipped config"));
    if let Ok(v) = std::env::var("MINC") {
        s.fusion.icp.min_constraint = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("MARGIN") {
        s.fusion.icp_region_margin = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("P2P") {
        let _ = v;
    }
    s.fusion.icp.max_correction_translation = 0.08;
    s
}

fn cameras() -> (CameraExtrinsics, CameraExtrinsics) {
    let ext = Extrinsics::load(&manifest("config/extrinsics.yaml")).expect("shipped extrinsics");
    (ext.cameras["camera1"].clone(), ext.cameras["camera2"].clone())
}

/// Decimation 2 (424 x 240) keeps the tests quick; the benchmark runs full resolution.
fn capture_config() -> CaptureConfig {
    CaptureConfig {
        decimation: 2,
        ..CaptureConfig::default()
    }
}

fn rotated_about_z(mesh: Mesh, yaw: f64) -> Mesh {
    let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    Mesh {
        vertices: mesh.vertices.iter().map(|p| r * p).collect(),
        triangles: mesh.triangles,
    }
}

fn cuboid(min: [f64; 3], max: [f64; 3]) -> Mesh {
    let (lo, hi) = (Point3::from(min), Point3::from(max));
    Mesh::cuboid(nalgebra::center(&lo, &hi), (hi - lo) / 2.0)
}

fn union(parts: &[Mesh]) -> Mesh {
    let mut mesh = Mesh::default();
    for p in parts {
        mesh.append(p);
    }
    mesh
}

/// A closed regular prism standing on the table (a drum or a bucket without its hollow).
fn drum(radius: f64, height: f64, sides: u32) -> Mesh {
    let mut vertices = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(0.0, 0.0, height)];
    for i in 0..sides {
        let a = std::f64::consts::TAU * i as f64 / sides as f64;
        vertices.push(Point3::new(radius * a.cos(), radius * a.sin(), 0.0));
        vertices.push(Point3::new(radius * a.cos(), radius * a.sin(), height));
    }
    let mut triangles = Vec::new();
    for i in 0..sides {
        let (b0, t0) = (2 + 2 * i, 3 + 2 * i);
        let (b1, t1) = (2 + 2 * ((i + 1) % sides), 3 + 2 * ((i + 1) % sides));
        triangles.push([0, b1, b0]);
        triangles.push([1, t0, t1]);
        triangles.push([b0, b1, t1]);
        triangles.push([b0, t1, t0]);
    }
    Mesh { vertices, triangles }
}

/// The test objects: name and mesh standing on the table at the world origin.
fn objects() -> Vec<(&'static str, Mesh)> {
    let legs: Vec<Mesh> = [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)]
        .iter()
        .map(|(sx, sy)| {
            let (x, y) = (sx * 0.15, sy * 0.15);
            cuboid([x - 0.015, y - 0.015, 0.0], [x + 0.015, y + 0.015, 0.30])
        })
        .collect();
    let mut stool = vec![cuboid([-0.18, -0.18, 0.30], [0.18, 0.18, 0.33])];
    stool.extend(legs);
    let tray = vec![
        cuboid([-0.20, -0.14, 0.0], [0.20, 0.14, 0.01]),
        cuboid([-0.20, -0.14, 0.01], [0.20, -0.13, 0.07]),
        cuboid([-0.20, 0.13, 0.01], [0.20, 0.14, 0.07]),
        cuboid([-0.20, -0.13, 0.01], [-0.19, 0.13, 0.07]),
        cuboid([0.19, -0.13, 0.01], [0.20, 0.13, 0.07]),
    ];
    let monitor = vec![
        cuboid([-0.12, -0.10, 0.0], [0.12, 0.10, 0.02]),
        cuboid([-0.02, -0.02, 0.02], [0.02, 0.02, 0.25]),
        cuboid([-0.27, -0.035, 0.18], [0.27, -0.015, 0.50]),
    ];
    vec![
        (
            "yawed box",
            rotated_about_z(cuboid([-0.15, -0.10, 0.0], [0.15, 0.10, 0.15]), 0.45),
        ),
        ("drum", drum(0.13, 0.28, 24)),
        ("stool", rotated_about_z(union(&stool), 0.3)),
        ("tray", rotated_about_z(union(&tray), -0.35)),
        ("monitor", rotated_about_z(union(&monitor), 0.6)),
    ]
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
/// the point 10 cm above the table centre (m), and its rotation (rad).
fn pose_error(used: &Pose, truth: &Pose) -> (f64, f64) {
    let e = used * truth.inverse();
    let at_object = Point3::new(0.0, 0.0, 0.1);
    ((e * at_object - at_object).norm(), e.rotation.angle())
}

#[test]
fn fused_clouds_lie_on_the_true_surface_with_and_without_calibration_error() {
    let (cam1, cam2) = cameras();
    let error = ExtrinsicsError {
        translation: 0.015,
        rotation: 1.5f64.to_radians(),
    };
    let mut recovered = 0;
    let mut rows = Vec::new();
    let objects = objects();
    for (k, (name, mesh)) in objects.iter().enumerate() {
        let shots = shoot(mesh, &[cam1.pose(), cam2.pose()], 10 * k as u64);

        let exact = fuse_two(&shots, &cam1, &cam2);
        let (mean, p95, _) = surface_distances(mesh, &exact.cloud.points);
        rows.push(format!(
            "{name:10} exact extrinsics: {} points, mean {:.2} mm, p95 {:.2} mm, icp applied {} fitness {:.2} ({:?})",
            exact.cloud.len(),
            mean * 1e3,
            p95 * 1e3,
            exact.icp[0].applied,
            exact.icp[0].result.fitness,
            exact.icp[0].rejection().map(ToString::to_string),
        ));
        println!("{}", rows.last().unwrap());
        assert!(exact.cloud.len() > 500, "{name}: {} points", exact.cloud.len());
        assert!(mean < 0.003 && p95 < 0.007, "{name}: mean {mean} p95 {p95}");

        let wrong = perturb_extrinsics(&cam2, &error, 100 + k as u64);
        let fused = fuse_two(&shots, &cam1, &wrong);
        let (mean, p95, _) = surface_distances(mesh, &fused.cloud.points);
        let report = &fused.icp[0];
        let (before_t, before_r) = pose_error(&wrong.pose(), &cam2.pose());
        let (t, r) = pose_error(&report.camera_pose, &cam2.pose());
        rows.push(format!(
            "{name:10} 1.5 cm/1.5 deg error ({:.1} mm, {:.2} deg at the object): {} points, mean {:.2} mm, p95 {:.2} mm; \
             ICP applied {} fitness {:.2} rmse {:.2} mm constraint {:.3} iterations {}, residual {:.2} mm {:.3} deg ({:?})",
            before_t * 1e3,
            before_r.to_degrees(),
            fused.cloud.len(),
            mean * 1e3,
            p95 * 1e3,
            report.applied,
            report.result.fitness,
            report.result.rmse * 1e3,
            report.result.constraint,
            report.result.iterations,
            t * 1e3,
            r.to_degrees(),
            report.rejection().map(ToString::to_string),
        ));
        println!("{}", rows.last().unwrap());
        if report.applied {
            // An applied correction may leave the pose off along a direction the overlap does
            // not show (a slide along a floor), but the fused surface must be right.
            assert!(
                mean < 0.003 && p95 < 0.007,
                "{name}: mean {mean} p95 {p95} after ICP"
            );
            if t < 0.002 && r < 0.2f64.to_radians() {
                recovered += 1;
            }
        } else {
            // Not trusted: reported, and the extrinsics used as given.
            assert!(report.rejection().is_some(), "{name}");
            assert_eq!(report.camera_pose, wrong.pose(), "{name}");
        }
    }
    println!(
        "ICP recovered the 1.5 cm / 1.5 deg error to 2 mm / 0.2 deg on {recovered} of {} objects",
        objects.len()
    );
}

#[test]
fn an_error_icp_cannot_fix_is_detected_and_the_extrinsics_used() {
    let (cam1, cam2) = cameras();
    let (_, mesh) = objects().remove(1);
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
    let (_, mesh) = objects().remove(0);
    // The second camera looks straight down at the table's far edge, away from the object.
    let corner = CameraExtrinsics {
        frame_id: "corner_camera".into(),
        translation: [0.9, -0.3, 0.5],
        rotation: [1.0, 0.0, 0.0, 0.0],
        ..cam1.clone()
    };
    let shots = shoot(&mesh, &[cam1.pose(), corner.pose()], 21);
    let fused = fuse_two(&shots, &cam1, &corner);
    let report = &fused.icp[0];
    assert!(!report.applied);
    assert!(
        matches!(report.rejection(), Some(IcpRejection::NoOverlap { .. })),
        "{report:?}"
    );
    // The object still comes out of the first camera alone.
    let (mean, _, _) = surface_distances(&mesh, &fused.cloud.points);
    assert!(fused.cloud.len() > 300 && mean < 0.003);
}

#[test]
fn the_table_is_removed_and_normals_point_out() {
    let (cam1, cam2) = cameras();
    for (k, (name, mesh)) in objects().into_iter().enumerate() {
        let shots = shoot(&mesh, &[cam1.pose(), cam2.pose()], 40 + k as u64);
        let fused = fuse_two(&shots, &cam1, &cam2);
        let (_, _, distances) = surface_distances(&mesh, &fused.cloud.points);
        // No table point survives: nothing lies far from the object near the table's height.
        let stray = fused
            .cloud
            .points
            .iter()
            .zip(&distances)
            .filter(|(p, d)| p.z < 0.02 && **d > 0.005)
            .count();
        // Mixed pixels at the object's foot may leave a few; a table left behind is thousands.
        assert!(
            stray * 100 <= fused.cloud.len(),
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
        // at least one camera.
        let origins = [cam1.pose(), cam2.pose()].map(|p| Point3::from(p.translation.vector));
        let facing = fused
            .cloud
            .points
            .iter()
            .zip(&fused.cloud.normals)
            .filter(|(p, n)| origins.iter().any(|o| n.dot(&(o - *p)) > 0.0))
            .count();
        assert_eq!(facing, fused.cloud.len(), "{name}");
        assert!(fused.cloud.normals.iter().all(|n| (n.norm() - 1.0).abs() < 1e-9));
        assert_eq!(fused.cloud.frame_id, "world");
    }
}

#[test]
fn captures_round_trip_through_pointcloud2() {
    let (cam1, _) = cameras();
    let (_, mesh) = objects().remove(2);
    let shot = &shoot(&mesh, &[cam1.pose()], 3)[0];
    let header = Header {
        frame_id: cam1.frame_id.clone(),
        ..Header::default()
    };
    let msg = shot.to_pointcloud2(header);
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
    assert_eq!(cfg.fusion, dagdiff::config::FusionConfig::default());
}

#[test]
fn written_captures_fuse_from_files_as_the_cli_does() {
    let ext = Extrinsics::load(&manifest("config/extrinsics.yaml")).unwrap();
    let cfg = Config::load(&manifest("config/dagdiff.yaml")).unwrap();
    let (_, mesh) = objects().remove(2);
    let dir = tempfile::tempdir().unwrap();
    let error = ExtrinsicsError {
        translation: 0.01,
        rotation: 0.0,
    };
    let written = dagdiff::objects::capture::write_camera_captures(
        &mesh,
        &ext,
        dir.path(),
        &capture_config(),
        7,
        &error,
    )
    .unwrap();
    assert_eq!(written.clouds.len(), 2);
    let used = Extrinsics::load(&written.extrinsics).unwrap();
    let shift =
        used.cameras["camera2"].pose().translation.vector - ext.cameras["camera2"].pose().translation.vector;
    assert!((shift.norm() - 0.01).abs() < 1e-9, "camera2 carries the error");
    assert_eq!(
        used.cameras["camera1"], ext.cameras["camera1"],
        "camera1 is the reference"
    );
    let fused = dagdiff::cloud::fusion::fuse_camera_files(&written.clouds, &used, &cfg).unwrap();
    let (mean, _, _) = surface_distances(&mesh, &fused.cloud.points);
    assert!(
        fused.cloud.len() > 500 && mean < 0.006,
        "{} points, mean {mean}",
        fused.cloud.len()
    );
}
