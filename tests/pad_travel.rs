//! On a partial view a pad's travel onto its contact must be space a camera saw empty: a pad
//! that reaches the cloud from an unseen side meets the back of what the cameras saw, and the
//! real surface on its side could be anywhere in the hidden space before it.

use std::path::Path;

use dagdiff::cloud::index::PointIndex;
use dagdiff::cloud::views::{DepthView, FreeSpace};
use dagdiff::cloud::ObjectCloud;
use dagdiff::config::Config;
use dagdiff::geometry::{tcp_pose, Pose};
use dagdiff::gripper::Gripper;
use dagdiff::objects::{sample_surface, test_objects};
use dagdiff::sim::capture::look_at_optical_pose;
use dagdiff::verify::{grasp_on_cloud, pad_travel_samples, CloudScene, Grasp, GraspReject};
use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};

mod common;
use common::shipped_grippers as grippers;

/// The plank's footprint (0.6 x 0.12 m, 2 cm thick on z = 0).
fn on_plank(x: f64, y: f64) -> bool {
    x.abs() <= 0.3 && y.abs() <= 0.06
}

/// Across the plank's 2 cm at its +y edge: approach -y, closing along z (the +y pad on top).
fn edge_grasp() -> Pose {
    tcp_pose(Point3::new(0.1, 0.04, 0.01), &-Vector3::y(), &Vector3::z()).unwrap()
}

/// The depth view of a camera 1 m from the plank along z (`above` or below it) that returns
/// `depth_at(x, y)` (world z of the first surface) over a 1.2 x 1 m grid of directions.
fn view(above: bool, depth_at: impl Fn(f64, f64) -> f64) -> DepthView {
    let (z, turn) = if above {
        (1.0, std::f64::consts::PI)
    } else {
        (-1.0, 0.0)
    };
    let pose = Pose::from_parts(
        Translation3::new(0.1, 0.0, z),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), turn),
    );
    let mut points = Vec::new();
    for i in -120..=120 {
        for j in -100..=100 {
            let (x, y) = (0.1 + i as f64 * 0.005, j as f64 * 0.005);
            points.push(Point3::new(x, y, depth_at(x, y)));
        }
    }
    DepthView::from_world_points(
        if above { "above" } else { "below" },
        &points,
        &pose,
        0.4f64.to_radians(),
    )
}

/// The shipped configuration, the xArm's gripper and the plank's complete cloud, on which
/// [`PlankEdge::check`] checks [`edge_grasp`] against a free-space model.
struct PlankEdge {
    cfg: Config,
    xarm: Gripper,
    cloud: ObjectCloud,
    index: PointIndex,
}

impl PlankEdge {
    fn new() -> PlankEdge {
        let mut cfg =
            Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/dagdiff.yaml")).unwrap();
        // The views' rays reach 25 cm from the grasp at the plank's height: the palm at the end
        // of a 10 cm approach check would leave them. These tests are about the pads' travel.
        cfg.planner.analytic.backoff_distance = 0.05;
        let (xarm, _) = grippers();
        let plank = test_objects().into_iter().find(|(n, _)| *n == "plank").unwrap().1;
        let cloud = sample_surface(&plank, 20_000, 3);
        let index = PointIndex::new(&cloud.points);
        PlankEdge {
            cfg,
            xarm,
            cloud,
            index,
        }
    }

    /// The edge grasp on the plank's cloud seen as `free` says.
    fn check(&self, free: &FreeSpace) -> Result<Grasp, GraspReject> {
        let scene = CloudScene::observed(&self.cloud, &self.index, None, Some(free));
        grasp_on_cloud(
            &scene,
            &self.xarm,
            &edge_grasp(),
            None,
            self.cfg.verification.collision_margin,
            self.cfg.planner.analytic.backoff_distance,
        )
    }
}

#[test]
fn the_pads_travel_must_be_seen_empty() {
    let plank = PlankEdge::new();
    let (cfg, check) = (&plank.cfg, |free: &FreeSpace| plank.check(free));
    let (margin, stop) = (cfg.fusion.free_space.margin, cfg.fusion.free_space.travel_stop);
    // One camera above (the plank's top, a floor 1 m down) and one below (its bottom, a
    // ceiling): each pad crosses space the camera on its side saw empty.
    let above = view(true, |x, y| if on_plank(x, y) { 0.02 } else { -1.0 });
    let below = |x: f64, y: f64| if on_plank(x, y) { 0.0 } else { 1.0 };
    let seen = FreeSpace::new(vec![above.clone(), view(false, below)], margin, stop);
    let ok = check(&seen).expect("both pads' travel seen");
    assert!((ok.width - 0.02).abs() < 1e-9);
    // The camera below now saw something 3 cm under the plank, right under the pads, and
    // nothing further: the lower finger at max opening is still in front of it (seen empty),
    // but most of the lower pad's travel up to the plank is hidden, from both cameras.
    let pad_zone = |x: f64, y: f64| (x - 0.1).abs() <= 0.02 && (y - 0.04).abs() <= 0.03;
    let curtain = view(false, |x, y| if pad_zone(x, y) { -0.03 } else { below(x, y) });
    let hidden = FreeSpace::new(vec![above.clone(), curtain], margin, stop);
    assert_eq!(check(&hidden), Err(GraspReject::Unobserved));
    // Something seen 14 mm under the plank: the last 14 mm of the lower pad's travel are
    // hidden. Within the margin (10 mm) of the curtain they count as at a surface; the 1-4 mm
    // beyond it are caught only if the travel is checked to within 3 mm of the contact (the
    // shipped stop), not 5 mm (the stop before it).
    let near_curtain = view(false, |x, y| if pad_zone(x, y) { -0.014 } else { below(x, y) });
    let near = |stop: f64| FreeSpace::new(vec![above.clone(), near_curtain.clone()], margin, stop);
    assert_eq!(
        (margin, stop),
        (0.01, 0.003),
        "the shipped free-space margin and stop"
    );
    assert_eq!(check(&near(stop)), Err(GraspReject::Unobserved));
    assert!(check(&near(0.005)).is_ok());
}

/// A camera low beside the plank (1.2 m off along +x, 12 cm under it, so it sees the plank's
/// underside 84 deg off its outward normal) and its returns: the underside, the +x end face and
/// a wall a metre beyond the plank's middle behind everything else.
fn low_side_view() -> DepthView {
    let pose = look_at_optical_pose(Point3::new(1.3, 0.04, -0.12), Point3::new(0.1, 0.04, 0.0)).unwrap();
    let mut points = Vec::new();
    for i in -150..=150 {
        for j in -30..=30 {
            points.push(Point3::new(i as f64 * 0.002, j as f64 * 0.002, 0.0));
        }
    }
    for j in -30..=30 {
        for k in 0..=10 {
            points.push(Point3::new(0.3, j as f64 * 0.002, k as f64 * 0.002));
        }
    }
    for j in -100..=100 {
        for k in -100..=100 {
            points.push(Point3::new(-1.0, j as f64 * 0.004, k as f64 * 0.004));
        }
    }
    // Bins of 0.1 deg: at 84 deg a bin of the underside spans 2 cm along it, and the nearest
    // depth in it would hide the last centimetres under the plank at a coarser angle.
    DepthView::from_world_points("low_side", &points, &pose, 0.1f64.to_radians())
}

#[test]
fn a_pad_must_press_a_face_seen_from_its_own_side() {
    let plank = PlankEdge::new();
    let f = &plank.cfg.fusion.free_space;
    let check = |free: FreeSpace| plank.check(&free);
    let above = view(true, |x, y| if on_plank(x, y) { 0.02 } else { -1.0 });
    let below = view(false, |x, y| if on_plank(x, y) { 0.0 } else { 1.0 });
    let with_views = |views: Vec<DepthView>, angle: f64| {
        FreeSpace::new(views, f.margin, f.travel_stop).with_face_angle(Some(angle))
    };
    assert_eq!(f.face_angle, 80f64.to_radians(), "the shipped face angle");
    // Each pad's face seen square on by the camera on its side.
    assert!(check(with_views(vec![above.clone(), below], f.face_angle)).is_ok());
    // The camera low beside the plank sees the lower pad's whole travel empty (its rays pass
    // under the plank to the underside and the wall beyond), but the underside only 84 deg off
    // its outward normal: the face the lower pad presses is not one it looked at.
    let side = low_side_view();
    assert_eq!(
        check(with_views(vec![above.clone(), side.clone()], f.face_angle)),
        Err(GraspReject::Unobserved)
    );
    // Without the face check (a free-space model built by hand) the travel alone passes it.
    assert!(check(FreeSpace::new(vec![above, side], f.margin, f.travel_stop)).is_ok());
}

#[test]
fn pad_travel_samples_lie_between_the_open_pads_and_their_contacts() {
    let (xarm, _) = grippers();
    let open = 0.5 * xarm.max_opening();
    let (spacing, stop) = (0.005, 0.003);
    let samples = pad_travel_samples(&xarm, [0.01, -0.01], spacing, stop);
    assert!(!samples.is_empty());
    for q in &samples {
        assert!(q.x.abs() <= 0.5 * xarm.pad_width() + 1e-12 && q.z.abs() <= 0.5 * xarm.pad_length() + 1e-12);
        // Between the open pad and `stop` short of the contact plane, on its own side.
        assert!(
            q.y.abs() <= open + 1e-12 && q.y.abs() >= 0.01 + stop - 1e-12,
            "{q:?}"
        );
    }
    let (upper, lower): (Vec<&Point3<f64>>, Vec<&Point3<f64>>) = samples.iter().partition(|q| q.y > 0.0);
    assert_eq!(upper.len(), lower.len());
    // Layers no more than `spacing` apart, from the open position down to the last one.
    let mut heights: Vec<f64> = upper.iter().map(|q| q.y).collect();
    heights.sort_by(f64::total_cmp);
    heights.dedup();
    assert!((heights[heights.len() - 1] - open).abs() < 1e-12);
    assert!(heights.windows(2).all(|w| w[1] - w[0] <= spacing + 1e-12));
    // The last layer is `stop` short of the contact.
    assert!((heights[0] - (0.01 + stop)).abs() < 1e-12, "{heights:?}");
    // A pad whose contact is within `stop` of its open position crosses nothing.
    assert!(pad_travel_samples(&xarm, [open - 0.001, -(open - 0.001)], spacing, stop).is_empty());
}
