//! A learned proposal lands near a grasp, rarely on it: `snap_to_grasp` must turn a proposal a
//! couple of centimetres and a few tens of degrees off a good grasp into a verified grasp near
//! it, and leave a proposal far from every surface alone.

use std::path::Path;

use dagdiff::cloud::index::PointIndex;
use dagdiff::config::Config;
use dagdiff::geometry::{tcp_pose, Pose};
use dagdiff::objects::{sample_surface, test_objects};
use dagdiff::sampling::analytic::{snap_to_grasp, SnapSearch};
use dagdiff::verify::{grasp_on_cloud, CloudScene, GraspReject};
use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};

mod common;
use common::shipped_grippers as grippers;

/// Across the plank's 2 cm, 1 cm in from its +y edge (0.6 x 0.12 m, 2 cm thick on z = 0): approach -y,
/// closing along z.
fn edge_grasp() -> Pose {
    tcp_pose(Point3::new(0.1, 0.05, 0.01), &-Vector3::y(), &Vector3::z()).unwrap()
}

#[test]
fn proposals_near_a_grasp_snap_onto_it_and_far_ones_do_not() {
    let cfg = Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/dagdiff.yaml")).unwrap();
    let plank = test_objects().into_iter().find(|(n, _)| *n == "plank").unwrap().1;
    let cloud = sample_surface(&plank, 20_000, 3);
    let index = PointIndex::new(&cloud.points);
    let scene = CloudScene::new(&cloud, &index, None);
    let v = &cfg.verification;
    let d = &cfg.planner.diffusion;
    let search = SnapSearch {
        radius: d.snap_radius,
        points: d.snap_points,
        rolls: d.snap_rolls,
    };
    let (xarm, lite) = grippers();
    for g in [&xarm, &lite] {
        let analytic = &cfg.planner.analytic;
        let check = |tcp: &Pose| {
            grasp_on_cloud(
                &scene,
                g,
                tcp,
                None,
                v.collision_margin,
                analytic.backoff_distance,
            )
        };
        let own = check(&edge_grasp());
        assert!(own.is_ok(), "the edge grasp itself must verify: {own:?}");
        // 2.5 cm past the edge (the jaws straddle nothing), turned 30 deg about the closing
        // axis and 10 deg about the approach.
        let off = Translation3::new(0.0, 0.035, 0.0)
            * edge_grasp()
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 30f64.to_radians())
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 10f64.to_radians());
        assert_eq!(check(&off).unwrap_err(), GraspReject::NoContact);
        let snapped = snap_to_grasp(&scene, g, &off, v.friction, v.collision_margin, analytic, search)
            .expect("a proposal 2.5 cm off a graspable edge snaps");
        assert!(check(&snapped.tcp).is_ok(), "the snapped grasp verifies");
        let moved = (snapped.tcp.translation.vector - off.translation.vector).norm();
        assert!(
            moved < 0.04,
            "snapped {moved:.3} m away: not the grasp it was heading for"
        );
        // The closing axis is the plank's normal either way (top and bottom faces).
        let closing = snapped.tcp.rotation * Vector3::y();
        assert!(closing.z.abs() > 0.95, "closing axis {closing:?}");

        // 20 cm above the plank is not near any grasp: the proposal's own rejection comes back.
        let far = Translation3::new(0.0, 0.0, 0.2) * edge_grasp();
        assert_eq!(
            snap_to_grasp(&scene, g, &far, v.friction, v.collision_margin, analytic, search).unwrap_err(),
            GraspReject::NoContact
        );
    }
}
