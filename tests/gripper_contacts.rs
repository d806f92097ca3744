//! Jaw contacts, collision and the test objects, on the shipped grippers (config/dagdiff.yaml).

use std::collections::HashMap;

use dagdiff::cloud::index::PointIndex;
use dagdiff::geometry::{tcp_pose, Pose};
use dagdiff::gripper::{
    close_on_cloud, close_on_mesh, close_within_reach, Gripper, NoContact, Pad, PadReach,
};
use dagdiff::objects::{sample_surface, test_objects, Mesh};
use dagdiff::quality::collision::{gripper_hits_cloud, gripper_hits_mesh, grippers_collide, MeshShape};
use nalgebra::{Point3, Vector3};

mod common;
use common::shipped_grippers as grippers;

fn object(name: &str) -> Mesh {
    test_objects()
        .into_iter()
        .find(|(n, _)| *n == name)
        .unwrap_or_else(|| panic!("no test object {name}"))
        .1
}

fn pose(at: [f64; 3], approach: [f64; 3], closing: [f64; 3]) -> Pose {
    tcp_pose(
        Point3::from(at),
        &Vector3::from(approach),
        &Vector3::from(closing),
    )
    .unwrap()
}

/// The plank (0.6 x 0.12 x 0.02 on z = 0) taken at its +y long edge, approaching along -y,
/// closing across the 2 cm thickness; the pads lie wholly on the plank.
fn plank_edge_grasp() -> Pose {
    pose([0.1, 0.04, 0.01], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0])
}

#[test]
fn cloud_contacts_across_the_plank_thickness() {
    let (xarm, _) = grippers();
    let cloud = sample_surface(&object("plank"), 20_000, 3);
    let jaw = close_on_cloud(&xarm, &plank_edge_grasp(), &cloud).unwrap();
    assert!((jaw.width - 0.02).abs() < 1e-9, "width {}", jaw.width);
    let [top, bottom] = jaw.contacts;
    // The +y pad is on the +z side (top face), pushing down; the other pushes up.
    assert!(
        (top.normal - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9,
        "{top:?}"
    );
    assert!(
        (bottom.normal - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-9,
        "{bottom:?}"
    );
    assert!((top.point.z - 0.02).abs() < 1e-9 && bottom.point.z.abs() < 1e-9);
    // Patch centres near the pad centre (TCP at x = 0.1, y = 0.04).
    for c in [top, bottom] {
        assert!(
            (c.point.xy() - nalgebra::Point2::new(0.1, 0.04)).norm() < 0.004,
            "{c:?}"
        );
    }
    // PCA normals on thin walls can come out flipped: flipping every normal changes nothing.
    let mut flipped = cloud.clone();
    flipped.normals.iter_mut().for_each(|n| *n = -*n);
    assert_eq!(close_on_cloud(&xarm, &plank_edge_grasp(), &flipped), Ok(jaw));
}

#[test]
fn too_narrow_and_bad_clouds() {
    let (xarm, _) = grippers();
    let mut spec = xarm.spec().clone();
    spec.min_opening = 0.03;
    let picky = Gripper::new(&spec);
    let plank = object("plank");
    let mut cloud = sample_surface(&plank, 20_000, 3);
    let shape = MeshShape::new(&plank).unwrap();
    for result in [
        close_on_cloud(&picky, &plank_edge_grasp(), &cloud),
        close_on_mesh(&picky, &plank_edge_grasp(), &shape),
    ] {
        match result {
            Err(NoContact::TooNarrow { width, min }) => {
                assert!((width - 0.02).abs() < 1e-5 && min == 0.03, "{width} {min}")
            }
            other => panic!("expected TooNarrow, got {other:?}"),
        }
    }
    cloud.normals.pop();
    assert_eq!(
        close_on_cloud(&xarm, &plank_edge_grasp(), &cloud),
        Err(NoContact::NormalsMismatch {
            points: 20_000,
            normals: 19_999
        })
    );
}

#[test]
fn mesh_contacts_agree_with_the_cloud() {
    let (xarm, lite) = grippers();
    let plank = object("plank");
    let shape = MeshShape::new(&plank).unwrap();
    let cloud = sample_surface(&plank, 20_000, 3);
    for (g, tcp) in [
        (&xarm, plank_edge_grasp()),
        (&lite, plank_edge_grasp()),
        // Pads half over the edge: the patch centre moves onto the plank in both versions.
        (&xarm, pose([-0.2, 0.06, 0.01], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0])),
        // Tilted 0.2 rad about the approach axis: still a valid grasp across the thickness.
        (
            &xarm,
            pose(
                [0.0, 0.04, 0.01],
                [0.0, -1.0, 0.0],
                [0.2f64.sin(), 0.0, 0.2f64.cos()],
            ),
        ),
    ] {
        let from_cloud = close_on_cloud(g, &tcp, &cloud).unwrap();
        let from_mesh = close_on_mesh(g, &tcp, &shape).unwrap();
        assert!(
            (from_cloud.width - from_mesh.width).abs() < 0.002,
            "{}: cloud {} mesh {}",
            g.model(),
            from_cloud.width,
            from_mesh.width
        );
        for (c, m) in from_cloud.contacts.iter().zip(&from_mesh.contacts) {
            assert!(
                (c.point - m.point).norm() < 0.004,
                "{}: {c:?} vs {m:?}",
                g.model()
            );
            assert!(c.normal.dot(&m.normal) > 0.999, "{}: {c:?} vs {m:?}", g.model());
            assert!((m.normal.norm() - 1.0).abs() < 1e-9);
        }
        assert!(from_mesh.contacts[0].normal.dot(&from_mesh.contacts[1].normal) < -0.999);
    }
}

/// Pads squeezing a wall square to the closing axis press one footprint from both sides: on a
/// sparse cloud (a few points per pad face, so each face's own patch centre lands millimetres
/// from the other's) both contacts still lie on one line along the closing axis, near the mesh
/// version's centres, so the pinch makes no couple that squeezing the wall does not.
#[test]
fn pads_on_a_wall_share_one_centre_however_sparse_the_cloud() {
    let (xarm, lite) = grippers();
    let plank = object("plank");
    let shape = MeshShape::new(&plank).unwrap();
    let tcp = plank_edge_grasp();
    for g in [&xarm, &lite] {
        let from_mesh = close_on_mesh(g, &tcp, &shape).unwrap();
        let mut apart = 0.0f64;
        for seed in 0..20 {
            // About one point per 2 cm^2 of the plank's surface: 2-6 points on each pad face.
            let cloud = sample_surface(&plank, 900, seed);
            let Ok(jaws) = close_on_cloud(g, &tcp, &cloud) else {
                continue;
            };
            let local = jaws.contacts.map(|c| tcp.inverse_transform_point(&c.point));
            let across = |p: &Point3<f64>| Vector3::new(p.x, 0.0, p.z);
            assert!(
                (across(&local[0]) - across(&local[1])).norm() < 1e-12,
                "{} seed {seed}: {local:?}",
                g.model()
            );
            for (c, m) in local.iter().zip(&from_mesh.contacts) {
                let m = tcp.inverse_transform_point(&m.point);
                apart = apart.max((across(c) - across(&m)).norm());
            }
        }
        // The centre of a few points still wanders over the pad face, but as one.
        assert!(apart < 0.012, "{}: {apart}", g.model());
    }
}

#[test]
fn pads_that_miss_find_nothing() {
    let (xarm, _) = grippers();
    let plank = object("plank");
    let cloud = sample_surface(&plank, 20_000, 3);
    let shape = MeshShape::new(&plank).unwrap();
    // 14 cm beyond the plank's edge: the fingertips are 0.1125 m from it.
    let tcp = pose([0.1, 0.2, 0.01], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]);
    assert_eq!(
        close_on_cloud(&xarm, &tcp, &cloud),
        Err(NoContact::NothingBetweenPads)
    );
    assert_eq!(
        close_on_mesh(&xarm, &tcp, &shape),
        Err(NoContact::NothingBetweenPads)
    );
}

#[test]
fn too_wide_and_one_sided() {
    let (xarm, _) = grippers();
    let plank = object("plank");
    let cloud = sample_surface(&plank, 20_000, 3);
    let shape = MeshShape::new(&plank).unwrap();
    // From above, closing across the 0.12 m width (max opening 0.085 m).
    let across = pose([0.0, 0.0, 0.015], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]);
    for result in [
        close_on_cloud(&xarm, &across, &cloud),
        close_on_mesh(&xarm, &across, &shape),
    ] {
        match result {
            Err(NoContact::TooWide { width, max }) => {
                assert_eq!(max, 0.085);
                assert!(width > max, "width {width}");
            }
            other => panic!("expected TooWide, got {other:?}"),
        }
    }
    // Shifted so the -y pad starts beyond the plank's edge and the +y pad on the plank.
    let shifted = pose([0.0, -0.03, 0.015], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]);
    let expected = Err(NoContact::OneSided { blocked: Pad::PlusY });
    assert_eq!(close_on_cloud(&xarm, &shifted, &cloud), expected);
    assert_eq!(close_on_mesh(&xarm, &shifted, &shape), expected);
}

#[test]
fn lite6_cannot_take_the_box_across_its_short_side() {
    let (_, lite) = grippers();
    let bx = object("box");
    assert!(lite.max_opening() < 0.25);
    let cloud = sample_surface(&bx, 20_000, 5);
    let shape = MeshShape::new(&bx).unwrap();
    // At the top face, closing across the 0.25 m side, at the centre and near an edge.
    for x in [0.0, 0.15] {
        let tcp = pose([x, 0.0, 0.195], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]);
        assert!(matches!(
            close_on_cloud(&lite, &tcp, &cloud),
            Err(NoContact::TooWide { .. })
        ));
        assert!(matches!(
            close_on_mesh(&lite, &tcp, &shape),
            Err(NoContact::TooWide { .. })
        ));
    }
}

/// A snap turns the gripper about its closing axis through one TCP position and gathers the
/// points its pads can reach once: every roll must close exactly as a pass over the whole
/// cloud does, hits and misses alike.
#[test]
fn one_pad_reach_serves_every_roll_about_its_centre() {
    let tray = sample_surface(&object("tray"), 40_000, 9);
    let index = PointIndex::new(&tray.points);
    let (xarm, lite) = grippers();
    let closing = Vector3::new(1.0, 0.0, 0.0);
    let mut closed = 0;
    for g in [&xarm, &lite] {
        // On the rim, inside the tray's floor, and in the air beside the tray.
        for at in [[0.221, 0.0, 0.055], [0.0, 0.05, 0.02], [0.5, 0.0, 0.05]] {
            let centre = Point3::from(at);
            let reach = PadReach::around(g, &centre, &index);
            for k in 0..8 {
                let roll = nalgebra::UnitQuaternion::from_axis_angle(
                    &nalgebra::Unit::new_normalize(closing),
                    k as f64 * std::f64::consts::FRAC_PI_4,
                );
                let tcp = pose(at, (roll * Vector3::new(0.0, 0.0, -1.0)).into(), closing.into());
                let full = close_on_cloud(g, &tcp, &tray);
                assert_eq!(
                    close_within_reach(g, &tcp, &tray, &reach),
                    full,
                    "{at:?} roll {k}"
                );
                closed += usize::from(full.is_ok());
            }
        }
    }
    assert!(
        closed >= 4,
        "too few rolls closed on the tray to compare contacts: {closed}"
    );
}

#[test]
#[should_panic(expected = "pad reach's centre")]
fn a_pad_reach_refuses_a_tcp_elsewhere() {
    let tray = sample_surface(&object("tray"), 5_000, 9);
    let index = PointIndex::new(&tray.points);
    let (xarm, _) = grippers();
    let reach = PadReach::around(&xarm, &Point3::new(0.221, 0.0, 0.055), &index);
    let tcp = pose([0.221, 0.0, 0.056], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]);
    let _ = close_within_reach(&xarm, &tcp, &tray, &reach);
}

#[test]
fn lite6_takes_the_thin_rims() {
    let (_, lite) = grippers();
    // Tray: 8 mm wall at x = 0.225, from above, closing along x.
    let tray = object("tray");
    let tcp = pose([0.221, 0.0, 0.055], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]);
    let from_mesh = close_on_mesh(&lite, &tcp, &MeshShape::new(&tray).unwrap()).unwrap();
    let from_cloud = close_on_cloud(&lite, &tcp, &sample_surface(&tray, 40_000, 9)).unwrap();
    assert!((from_mesh.width - 0.008).abs() < 1e-5, "{from_mesh:?}");
    assert!((from_cloud.width - 0.008).abs() < 0.001, "{from_cloud:?}");
    // Bucket: the rolled rim is a 14 mm bead on a 5 mm wall; the pads span the bead.
    let bucket = object("bucket");
    let tcp = pose([0.132, 0.0, 0.243], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]);
    let jaw = close_on_mesh(&lite, &tcp, &MeshShape::new(&bucket).unwrap()).unwrap();
    assert!((jaw.width - 0.014).abs() < 0.0005, "{jaw:?}");
    let xarm = grippers().0;
    assert!(close_on_mesh(&xarm, &tcp, &MeshShape::new(&bucket).unwrap()).is_ok());
}

#[test]
fn gripper_against_the_box() {
    let (xarm, _) = grippers();
    let bx = object("box");
    let shape = MeshShape::new(&bx).unwrap();
    let cloud = sample_surface(&bx, 20_000, 11);
    let open = xarm.max_opening();
    // Fingers through the top face.
    let through = pose([0.0, 0.0, 0.2], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]);
    assert!(gripper_hits_mesh(&xarm, &through, open, &shape, 0.0));
    assert!(gripper_hits_cloud(&xarm, &through, open, &cloud.points, 0.002));
    // Fingertips 5 cm above the top face.
    let above = pose([0.0, 0.0, 0.2 + 0.0125 + 0.05], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]);
    assert!(!gripper_hits_mesh(&xarm, &above, open, &shape, 0.002));
    assert!(!gripper_hits_cloud(&xarm, &above, open, &cloud.points, 0.002));
    // ... but a margin larger than the gap catches it.
    assert!(gripper_hits_mesh(&xarm, &above, open, &shape, 0.051));
    assert!(gripper_hits_cloud(&xarm, &above, open, &cloud.points, 0.055));
    // Wholly inside the box: the mesh's solid catches it; a surface cloud cannot.
    let inside = pose([0.06, 0.0, 0.1], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
    for part in xarm.parts(&inside, open) {
        let c = Point3::from(part.pose.translation.vector);
        assert!(shape.contains(&c), "part centre {c} inside the box");
    }
    assert!(gripper_hits_mesh(&xarm, &inside, open, &shape, 0.0));
    assert!(!gripper_hits_cloud(&xarm, &inside, open, &cloud.points, 0.0));
}

#[test]
fn two_grippers() {
    let (xarm, lite) = grippers();
    let a = pose([0.0, 0.0, 0.3], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]);
    assert!(grippers_collide(&xarm, &a, 0.085, &lite, &a, 0.044, 0.0));
    let far = pose([0.6, 0.0, 0.3], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]);
    assert!(!grippers_collide(&xarm, &a, 0.085, &lite, &far, 0.044, 0.002));
    // Face to face along x with their fingertips 1 cm apart.
    let left = pose([-0.005 - 0.0125, 0.0, 0.3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
    let right = pose([0.005 + 0.0075, 0.0, 0.3], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
    // The xArm half closed so its fingers face the Lite 6 fingers across the gap.
    assert!(!grippers_collide(&xarm, &left, 0.05, &lite, &right, 0.044, 0.009));
    assert!(grippers_collide(&xarm, &left, 0.05, &lite, &right, 0.044, 0.011));
}

#[test]
fn test_objects_are_closed_outward_and_dual_arm_sized() {
    let objects = test_objects();
    let names: Vec<&str> = objects.iter().map(|o| o.0).collect();
    for required in ["box", "tray", "bucket", "cylinder", "plank"] {
        assert!(names.contains(&required), "{required} missing from {names:?}");
    }
    for (name, mesh) in &objects {
        // Closed and consistently oriented: each directed edge once, its reverse once.
        let mut edges: HashMap<(u32, u32), usize> = HashMap::new();
        for t in &mesh.triangles {
            for k in 0..3 {
                *edges.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        for (&(a, b), &n) in &edges {
            assert_eq!(n, 1, "{name}: edge {a}-{b} used {n} times in one direction");
            assert_eq!(edges.get(&(b, a)), Some(&1), "{name}: edge {a}-{b} is a boundary");
        }
        let mut volume = 0.0;
        for (i, t) in mesh.triangles.iter().enumerate() {
            let [a, b, c] = t.map(|k| mesh.vertices[k as usize].coords);
            volume += a.dot(&b.cross(&c)) / 6.0;
            assert!(
                mesh.triangle_normal_area(i).1 > 1e-9,
                "{name}: degenerate triangle {i}"
            );
        }
        assert!(volume > 0.0, "{name}: signed volume {volume}");
        let shape = MeshShape::new(mesh).unwrap();
        let (lo, hi) = shape.bounds();
        let size = hi - lo;
        assert!(lo.z.abs() < 1e-12, "{name}: bottom at {}", lo.z);
        assert!(
            (lo.x + hi.x).abs() < 1e-9 && (lo.y + hi.y).abs() < 1e-9,
            "{name}: off centre"
        );
        let largest = size.max();
        assert!((0.25..=0.8).contains(&largest), "{name}: largest size {largest}");
    }
}

/// Where a pad first overlaps the mesh when it moves from its start towards the centre, by
/// the overlap test alone: 1 mm steps, then bisection to 10 um. The pads' travel along the
/// closing axis, m, or `None` if nothing is met within the max opening.
fn stepped_first_overlap(g: &Gripper, tcp: &Pose, shape: &MeshShape, plus: bool) -> Option<f64> {
    let half_t = 0.5 * g.finger_thickness();
    let half = Vector3::new(0.5 * g.pad_width(), half_t, 0.5 * g.pad_length());
    let start = 0.5 * g.max_opening() + half_t;
    let sign = if plus { 1.0 } else { -1.0 };
    let overlaps = |travel: f64| {
        let pad = tcp * nalgebra::Translation3::new(0.0, sign * (start - travel), 0.0);
        shape.box_hits(&pad, &half, 0.0)
    };
    let mut hi = 0.0;
    while !overlaps(hi) {
        hi += 0.001;
        if hi > g.max_opening() {
            return None;
        }
    }
    let mut lo = (hi - 0.001f64).max(0.0);
    while hi - lo > 1e-5 {
        let mid = 0.5 * (lo + hi);
        if overlaps(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}

/// The mesh version stops each pad where it first touches the mesh, checked against the exact
/// overlap test stepped along the pad's path, on library objects with thin parts beside each
/// other (a bucket's ears, bail and rolled rim; a basin's lip; a drone frame's arms), at poses
/// about their surfaces. parry's shape cast alone stopped short of any surface on many of
/// these (13 mm short beside a bucket's ear), so the contacts came from surface the pads never
/// reached.
#[test]
fn mesh_contacts_are_where_the_pads_first_touch() {
    use rand::{Rng, SeedableRng};
    let (xarm, lite) = grippers();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (mut checked, mut contacts_checked) = (0, 0);
    for (family, seed) in [("bucket", 21), ("basin", 32), ("drone_frame", 3)] {
        let mesh = dagdiff::objects::library::build(family, seed).unwrap().mesh;
        let shape = MeshShape::new(&mesh).unwrap();
        let surface = sample_surface(&mesh, 400, seed);
        for (i, p) in surface.points.iter().enumerate() {
            let g = if i % 2 == 0 { &xarm } else { &lite };
            let mut unit = || {
                Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
            };
            let (approach, closing) = (unit(), unit());
            let at = p - surface.normals[i] * 0.003 + unit() * 0.004;
            let Some(tcp) = tcp_pose(at, &approach, &closing) else {
                continue;
            };
            let Ok(jaws) = close_on_mesh(g, &tcp, &shape) else {
                continue;
            };
            let travel = [true, false].map(|plus| stepped_first_overlap(g, &tcp, &shape, plus).unwrap());
            let width = g.max_opening() - travel[0] - travel[1];
            assert!(
                (jaws.width - width).abs() < 2e-4,
                "{family} #{seed}, {} at {tcp:?}: width {:.5} where the pads first touch {width:.5}",
                g.model(),
                jaws.width
            );
            for c in jaws.contacts {
                // A contact sits on its pad's plane over the patch's centre: near the surface,
                // within about the patch depth of it where a tilted face falls away under the
                // pad (4.6 mm at most here; the short stops' witnesses were 13 mm off).
                let d = shape.signed_distance(&c.point).abs();
                assert!(
                    d < 0.005,
                    "{family} #{seed}, {}: contact {c:?} {d:.4} m off the surface",
                    g.model()
                );
                contacts_checked += 1;
            }
            checked += 1;
        }
    }
    // Most poses about a surface close on it.
    assert!(checked > 300, "only {checked} of 1200 poses closed on the meshes");
    assert_eq!(contacts_checked, 2 * checked);
}

/// A bar 2 cm wide and 5 mm thick along x (20 cm long, centred on the origin), its surface
/// sampled every millimetre with outward normals.
fn flat_bar() -> dagdiff::cloud::ObjectCloud {
    let (mut points, mut normals) = (Vec::new(), Vec::new());
    let mut face = |n: [f64; 3], at: &dyn Fn(f64, f64) -> [f64; 3], (nu, nv): (usize, usize)| {
        for u in 0..=nu {
            for v in 0..=nv {
                points.push(Point3::from(at(u as f64 * 0.001, v as f64 * 0.001)));
                normals.push(Vector3::from(n));
            }
        }
    };
    face([0.0, 0.0, 1.0], &|u, v| [u - 0.1, v - 0.01, 0.0025], (200, 20));
    face([0.0, 0.0, -1.0], &|u, v| [u - 0.1, v - 0.01, -0.0025], (200, 20));
    face([0.0, 1.0, 0.0], &|u, v| [u - 0.1, 0.01, v - 0.0025], (200, 5));
    face([0.0, -1.0, 0.0], &|u, v| [u - 0.1, -0.01, v - 0.0025], (200, 5));
    dagdiff::cloud::ObjectCloud {
        frame_id: "world".into(),
        points,
        normals,
        surface_centroid: None,
    }
}

/// Jaws closing nearly along a flat bar (20 deg from its length) meet it where it passes
/// under the pads' rims: every face there runs along the closing axis (the top and bottom
/// 70 deg from it, the sides 90), so neither pad has a face to press and the cloud refuses the
/// grasp. Which face's normal such a contact takes is a guess; on a basin's lip one held 1.9
/// times the weight on the cloud and 0.4 on the mesh. Closing 45 deg from the length, the bar
/// runs on past the pads towards the palm and the bare fingers meet it first; across the
/// thickness the pads press the top and bottom faces squarely.
#[test]
fn a_pad_meeting_only_an_edge_presses_nothing() {
    let (xarm, _) = grippers();
    let bar = flat_bar();
    let closing_at = |deg: f64| {
        let a = deg.to_radians();
        pose([0.0; 3], [-a.sin(), 0.0, a.cos()], [a.cos(), 0.0, a.sin()])
    };
    assert_eq!(
        close_on_cloud(&xarm, &closing_at(20.0), &bar).map(|j| j.width),
        Err(NoContact::EdgeOnly { pad: Pad::PlusY })
    );
    assert!(matches!(
        close_on_cloud(&xarm, &closing_at(45.0), &bar),
        Err(NoContact::FingerFirst { .. })
    ));
    let jaws = close_on_cloud(&xarm, &closing_at(90.0), &bar).unwrap();
    let [plus, minus] = jaws.contacts;
    assert!(plus.normal.z < -0.99 && minus.normal.z > 0.99, "90 deg: {jaws:?}");
}

/// A 6 mm wall under a 40 mm cap, taken from above at the wall with the pads on it: the bare
/// fingers (between the pads and the palm) are beside the cap, which stops them 17 mm before the
/// pads reach the wall. Neither version may report the wall's contacts.
#[test]
fn a_finger_stopped_above_its_pad_is_no_contact() {
    let (xarm, _) = grippers();
    let mut capped = Mesh::cuboid(Point3::new(0.0, 0.0, 0.035), Vector3::new(0.1, 0.003, 0.035));
    capped.append(&Mesh::cuboid(
        Point3::new(0.0, 0.0, 0.08),
        Vector3::new(0.1, 0.02, 0.01),
    ));
    let tcp = pose([0.0, 0.0, 0.05], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]);
    let shape = MeshShape::new(&capped).unwrap();
    assert!(!gripper_hits_mesh(&xarm, &tcp, xarm.max_opening(), &shape, 0.0));
    let first = |r: Result<_, NoContact>| match r {
        Err(NoContact::FingerFirst { gap, .. }) => gap,
        other => panic!("expected the finger to stop first, got {other:?}"),
    };
    let on_mesh = first(close_on_mesh(&xarm, &tcp, &shape));
    assert!((on_mesh - 0.017).abs() < 1e-3, "mesh: {on_mesh}");
    let cloud = sample_surface(&capped, 40_000, 5);
    let on_cloud = first(close_on_cloud(&xarm, &tcp, &cloud));
    assert!((on_cloud - 0.017).abs() < 2e-3, "cloud: {on_cloud}");
    // Without the cap the same grasp closes on the wall, centred on it.
    let wall = Mesh::cuboid(Point3::new(0.0, 0.0, 0.035), Vector3::new(0.1, 0.003, 0.035));
    let jaws = close_on_mesh(&xarm, &tcp, &MeshShape::new(&wall).unwrap()).unwrap();
    assert!(
        (jaws.width - 0.006).abs() < 1e-4 && jaws.offset.abs() < 1e-4,
        "{jaws:?}"
    );
}

/// The jaws close symmetrically about the TCP: the contacts' middle is reported, so a TCP off
/// the wall's middle shows it (and verification refuses it past MAX_TCP_OFFSET).
#[test]
fn the_jaws_middle_is_reported_on_cloud_and_mesh() {
    let (xarm, _) = grippers();
    let wall = Mesh::cuboid(Point3::new(0.0, 0.0, 0.035), Vector3::new(0.1, 0.0035, 0.035));
    let off = pose([0.0, 0.0076, 0.05], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]);
    let mesh = close_on_mesh(&xarm, &off, &MeshShape::new(&wall).unwrap()).unwrap();
    let cloud = close_on_cloud(&xarm, &off, &sample_surface(&wall, 20_000, 2)).unwrap();
    for jaws in [mesh, cloud] {
        assert!((jaws.offset + 0.0076).abs() < 5e-4, "{jaws:?}");
    }
}
