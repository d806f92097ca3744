//! Verification on the observed cloud: jaw contacts, jaw width, friction cones, collision along
//! the approach, and the pair's wrench test. Every sampler's output goes through here before it
//! can be published.

use nalgebra::{Point3, Translation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::cloud::fusion::ContactNormalParams;
use crate::cloud::icp::pca_normal;
use crate::cloud::index::PointIndex;
use crate::cloud::views::FreeSpace;
use crate::cloud::ObjectCloud;
use crate::geometry::Pose;
use crate::gripper::{
    close_on_indexed_cloud, close_within_reach, pair_contacts, Contact, Gripper, JawContacts, PadReach,
};
use crate::quality::collision::{gripper_hits_cloud, grippers_collide, swept_gripper_hits_cloud};
use crate::quality::wrench::{contact_frame, HandLimits, HoldingForces, WrenchTest};
use crate::reach::ArmParams;

mod grasp;
mod pair;

pub use grasp::*;
pub use pair::*;

/// Parameters of the physical checks every published pair passes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VerificationParams {
    /// Coulomb friction coefficient at the pads.
    pub friction: f64,
    /// Mass of the object a plan verifies pairs for, kg, unless the request names one
    /// (`--mass`, the node's `object_mass`).
    pub object_mass: f64,
    /// Gravitational acceleration, m/s^2, along world -z.
    pub gravity: f64,
    /// Height of the lift the pairs must survive, m ...
    pub lift_height: f64,
    /// ... and its duration, s, on a smoothstep profile: peak acceleration `6 h / T^2`
    /// ([`VerificationParams::lift_acceleration`]).
    pub lift_time: f64,
    /// Clearance the grippers must keep from the observed cloud and from each other, m.
    pub collision_margin: f64,
    /// A published pair must hold this many times the object's weight on the observed cloud
    /// (>= 1): observed contacts are not the true ones, and the excess covers the difference.
    pub load_safety: f64,
    /// A published pair must also be in force closure by at least this Ferrari-Canny margin
    /// (unit contact forces, torques over the object's radius; `ranked.closure_margin`): the
    /// wrench test asks about gravity only, and a pair that barely resists other wrenches holds
    /// by contact details the cloud does not pin down.
    #[serde(default = "default_min_closure_margin")]
    pub min_closure_margin: f64,
}

/// The shipped values (`config/dagdiff.yaml`'s `verification` section).
impl Default for VerificationParams {
    fn default() -> Self {
        VerificationParams {
            friction: 0.4,
            object_mass: 0.5,
            gravity: 9.81,
            lift_height: 0.10,
            lift_time: 0.5,
            collision_margin: 0.002,
            load_safety: 1.2,
            min_closure_margin: default_min_closure_margin(),
        }
    }
}

fn default_min_closure_margin() -> f64 {
    0.001
}

impl VerificationParams {
    /// Peak upward acceleration of the configured lift, m/s^2: a smoothstep of height h over
    /// time T, `h (3 s^2 - 2 s^3)`, peaks at `6 h / T^2` (0 without a lift).
    pub fn lift_acceleration(&self) -> f64 {
        if self.lift_time > 0.0 {
            6.0 * self.lift_height / (self.lift_time * self.lift_time)
        } else {
            0.0
        }
    }

    /// The force a pair must resist to lift `mass` kg with the configured lift, world frame, N:
    /// its weight plus the inertia of the lift's peak acceleration.
    pub fn lift_force(&self, mass: f64) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, -mass * (self.gravity + self.lift_acceleration()))
    }
}

impl ContactNormalParams {
    /// The check to run, when on.
    pub fn check(&self) -> Option<crate::verify::ContactNormalCheck> {
        self.check.then_some(crate::verify::ContactNormalCheck {
            radii: self.radii,
            max_angle: self.max_angle,
        })
    }
}

/// One gripper's verified grasp on the object.
#[derive(Debug, Clone, PartialEq)]
pub struct Grasp {
    /// TCP pose in the cloud's frame.
    pub tcp: Pose,
    /// Jaw opening at contact, m.
    pub width: f64,
    /// The two pad contacts, normals into the object.
    pub contacts: [Contact; 2],
}

/// The observed cloud with what verification needs to query it quickly.
pub struct CloudScene<'a> {
    /// The object's points and normals, in the cloud's frame.
    pub cloud: &'a ObjectCloud,
    /// Nearest-neighbour index over `cloud.points`.
    pub index: &'a PointIndex,
    /// Typical distance between neighbouring points, m.
    pub spacing: f64,
    /// Where gravity acts: the cloud's centroid on a complete cloud, the observed footprint's
    /// centre on a partial view ([`CloudScene::observed`]).
    pub centre: Point3<f64>,
    /// Largest distance of a point from `centre`, m: the torque scale of the closure margin.
    pub radius: f64,
    /// Height of the table top the object stands on, when the cloud is in the cell's frame
    /// (the world origin is on the table surface): no gripper part may go below it.
    pub table_z: Option<f64>,
    /// What the cameras saw as empty, when the cloud is a partial view: every single grasp's
    /// open gripper must then lie in known-free space. `None`: unseen space counts as free.
    pub free_space: Option<&'a FreeSpace>,
    /// On a partial view, the pad contacts' normals must be steady across scales.
    pub contact_normals: Option<ContactNormalCheck>,
    /// How far (m, across gravity) the true centre of gravity may lie from `centre`: a pair
    /// must hold with gravity anywhere in the square of this half-side about it. 0: at `centre`.
    pub centre_tolerance: f64,
}

impl<'a> CloudScene<'a> {
    /// A complete cloud (every side sampled): gravity at its centroid, no free-space check.
    pub fn new(cloud: &'a ObjectCloud, index: &'a PointIndex, table_z: Option<f64>) -> CloudScene<'a> {
        CloudScene::with_centre(cloud, index, table_z, cloud.centre_of_gravity(), None)
    }

    /// A cloud fused from cameras that saw the object from some sides only: gravity at
    /// [`observed_centre`] (the visible centroid sits towards the cameras; with `free_space`,
    /// its cameras' positions tell whether they saw the object from opposite sides), and, with
    /// `free_space`, grasps must keep the open gripper where some camera saw empty space.
    pub fn observed(
        cloud: &'a ObjectCloud,
        index: &'a PointIndex,
        table_z: Option<f64>,
        free_space: Option<&'a FreeSpace>,
    ) -> CloudScene<'a> {
        let cameras: Vec<Point3<f64>> = free_space
            .map(|f| {
                f.views
                    .iter()
                    .map(|v| Point3::from(v.pose().translation.vector))
                    .collect()
            })
            .unwrap_or_default();
        let (centre, tolerance) = observed_centre(cloud, table_z, &cameras);
        CloudScene::with_centre(cloud, index, table_z, centre, free_space).with_centre_tolerance(tolerance)
    }

    fn with_centre(
        cloud: &'a ObjectCloud,
        index: &'a PointIndex,
        table_z: Option<f64>,
        centre: Point3<f64>,
        free_space: Option<&'a FreeSpace>,
    ) -> CloudScene<'a> {
        let radius = cloud
            .points
            .iter()
            .map(|p| (p - centre).norm())
            .fold(0.0, f64::max);
        CloudScene {
            cloud,
            index,
            spacing: median_spacing(cloud, index),
            centre,
            radius,
            table_z,
            free_space,
            contact_normals: None,
            centre_tolerance: 0.0,
        }
    }

    /// The scene with the contact-normal check on (`Some`) or off.
    pub fn with_contact_normals(self, check: Option<ContactNormalCheck>) -> CloudScene<'a> {
        CloudScene {
            contact_normals: check,
            ..self
        }
    }

    /// The scene with pairs asked to hold for any centre of gravity within `tolerance` (m,
    /// across gravity) of the estimate, or within the estimate's own tolerance where that is
    /// larger ([`observed_centre`]).
    pub fn with_centre_tolerance(self, tolerance: f64) -> CloudScene<'a> {
        CloudScene {
            centre_tolerance: tolerance.max(self.centre_tolerance).max(0.0),
            ..self
        }
    }

    /// Where gravity is applied when a pair is tested: the estimate, then, with a tolerance,
    /// the four corners of the square of that half-side about it, in the plane across gravity
    /// (`down`, any length). The centres at which given contacts hold a given load form a convex
    /// set (the torque balance is linear in the centre and in the forces), so holding at the
    /// corners proves holding over the whole square, which covers the disc of that radius.
    pub fn gravity_centres(&self, down: &Vector3<f64>) -> impl Iterator<Item = Point3<f64>> {
        let t = self.centre_tolerance;
        let axis = down.try_normalize(1e-12).unwrap_or_else(Vector3::z);
        let [u, v, _] = contact_frame(&axis);
        let corners = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
            .map(|(a, b)| self.centre + (u * a + v * b) * t);
        let used = if t > 0.0 { corners.len() } else { 0 };
        std::iter::once(self.centre).chain(corners.into_iter().take(used))
    }
}

/// The smallest load factor of `contacts` over the scene's gravity centres, if at least
/// `min_load` (at least 1) at every one of them.
pub fn holds_over_centres(
    test: &WrenchTest,
    contacts: &[Contact],
    scene: &CloudScene,
    min_load: f64,
) -> Option<f64> {
    scene
        .gravity_centres(&test.external_force)
        .try_fold(f64::INFINITY, |least, centre| {
            test.holds_at_least(contacts, &centre, min_load)
                .map(|load| least.min(load))
        })
}

/// The centre of the observed points' axis-aligned bounding box (frame axes), m.
pub fn bounding_box_centre(points: &[Point3<f64>]) -> Point3<f64> {
    let (lo, hi) = points.iter().fold(
        (
            Point3::from([f64::INFINITY; 3]),
            Point3::from([f64::NEG_INFINITY; 3]),
        ),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    );
    if points.is_empty() {
        Point3::origin()
    } else {
        nalgebra::center(&lo, &hi)
    }
}

/// Cameras whose horizontal directions from the object lie at least this far apart (rad) see it
/// from opposite sides ([`observed_centre`]).
const OPPOSITE_VIEWS: f64 = 2.0 * std::f64::consts::FRAC_PI_3;

/// On views from opposite sides, how far (m, horizontally) the visible centroid may lie from the
/// observed footprint's centre for the object to count as symmetric ([`observed_centre`]).
const SYMMETRIC_OFFSET: f64 = 0.02;

/// How far (m, across gravity) the true centre of gravity may lie from the visible centroid when
/// [`observed_centre`] takes it: on the test split's asymmetric objects seen from opposite
/// corners it was 1-11 mm off.
const CENTROID_TOLERANCE: f64 = 0.01;

/// The centre-of-gravity estimate for a partly seen object standing on the table: the middle of
/// the observed points' xy extent (cameras that see one side of an object still see most of its
/// footprint: rims, tops, far edges), at the height of the visible centroid; without a table, the
/// cloud's centroid.
///
/// The footprint's middle is the centre of gravity only of a symmetric object: it is 8 cm off on
/// a saucepan (its handle) and 3 cm on a three-legged stool, where the visible centroid, seen
/// from opposite corners 1 m away, is 3-10 mm off. So when two of `cameras` (their positions)
/// see the object from opposite sides, where the visible surface does not lean towards one
/// camera, and the visible centroid lies more than [`SYMMETRIC_OFFSET`] from the footprint's
/// middle, the centroid is the estimate. A symmetric object keeps the footprint's middle, fixed
/// by its extreme points seen from both sides to a millimetre or two, where the centroid of what
/// was seen is off by a few (a tray's wall pinches hold only within that).
///
/// Returns the estimate and how far across gravity (m) the pairs must hold around it: 0, or
/// [`CENTROID_TOLERANCE`] when the centroid is taken.
pub fn observed_centre(
    cloud: &ObjectCloud,
    table_z: Option<f64>,
    cameras: &[Point3<f64>],
) -> (Point3<f64>, f64) {
    let centroid = cloud.centroid();
    match table_z {
        Some(_) if !cloud.is_empty() => {
            let b = bounding_box_centre(&cloud.points);
            let footprint = Point3::new(b.x, b.y, centroid.z);
            let lopsided = (centroid - footprint).norm() > SYMMETRIC_OFFSET;
            if lopsided && seen_from_opposite_sides(cameras, &footprint) {
                (centroid, CENTROID_TOLERANCE)
            } else {
                (footprint, 0.0)
            }
        }
        _ => (centroid, 0.0),
    }
}

/// Whether some two of `cameras` lie at least [`OPPOSITE_VIEWS`] apart in azimuth about
/// `centre`.
fn seen_from_opposite_sides(cameras: &[Point3<f64>], centre: &Point3<f64>) -> bool {
    let azimuths: Vec<f64> = cameras
        .iter()
        .filter(|c| (c.x - centre.x).hypot(c.y - centre.y) > 1e-9)
        .map(|c| (c.y - centre.y).atan2(c.x - centre.x))
        .collect();
    azimuths.iter().enumerate().any(|(i, a)| {
        azimuths[i + 1..].iter().any(|b| {
            let d = (a - b).rem_euclid(std::f64::consts::TAU);
            d.min(std::f64::consts::TAU - d) >= OPPOSITE_VIEWS
        })
    })
}

/// Median nearest-neighbour distance over (a sample of) the cloud.
fn median_spacing(cloud: &ObjectCloud, index: &PointIndex) -> f64 {
    let step = (cloud.len() / 256).max(1);
    let mut d: Vec<f64> = cloud
        .points
        .iter()
        .step_by(step)
        .filter_map(|p| {
            let nn = index.knn(p, 2);
            nn.get(1).map(|&j| (cloud.points[j] - p).norm())
        })
        .collect();
    if d.is_empty() {
        return 0.005;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2].max(1e-4)
}

/// The size of a sphere around the TCP that holds the whole gripper (jaws open), m.
pub fn gripper_reach_radius(g: &Gripper) -> f64 {
    let s = g.spec();
    let x = s.palm[0].max(s.finger_width);
    let y = s.palm[1].max(s.max_opening + 2.0 * s.finger_thickness);
    let z = s.palm[2] + s.finger_length;
    (x * x + y * y + z * z).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene_check(cloud: &ObjectCloud, contact: Contact) -> bool {
        let index = PointIndex::new(&cloud.points);
        let scene = CloudScene::new(cloud, &index, None);
        let check = ContactNormalCheck {
            radii: [0.01, 0.02],
            max_angle: 40f64.to_radians(),
        };
        check.steady(&scene, &contact)
    }

    /// A 2 mm grid along y in [-5, 5] cm: a strip of the plane z = 0 (x in [-4, 4] mm, or
    /// [-5, 5] cm when `plane`), and from its +x edge a face falling at 75 deg for 2.8 cm: the
    /// top of a part narrower than the larger radius, whose side faces dominate there.
    fn strip(plane: bool) -> ObjectCloud {
        let (mut points, mut normals) = (Vec::new(), Vec::new());
        let half = if plane { 25 } else { 2 };
        let tilt = 75f64.to_radians();
        for j in -25..=25 {
            let y = j as f64 * 0.002;
            for i in -half..=half {
                points.push(Point3::new(i as f64 * 0.002, y, 0.0));
                normals.push(Vector3::z());
            }
            if !plane {
                for k in 1..15 {
                    let d = k as f64 * 0.002;
                    points.push(Point3::new(0.004 + d * tilt.cos(), y, -d * tilt.sin()));
                    normals.push(Vector3::new(tilt.sin(), 0.0, tilt.cos()));
                }
            }
        }
        ObjectCloud {
            frame_id: "world".into(),
            points,
            normals,
            surface_centroid: None,
        }
    }

    #[test]
    fn a_contact_on_a_plane_is_steady_and_one_atop_a_narrow_part_is_not() {
        let contact = Contact {
            point: Point3::origin(),
            normal: -Vector3::z(),
        };
        assert!(scene_check(&strip(true), contact));
        // The 1 cm ball is mostly the strip, the 2 cm one mostly the side face: 58 deg apart
        // from the strip's normal (measured with numpy on these points).
        assert!(!scene_check(&strip(false), contact));
        // A cloud normal that is not the surface's is unsteady even on a plane.
        let tilted = Contact {
            point: Point3::origin(),
            normal: -Vector3::new(1.0, 0.0, 1.0).normalize(),
        };
        assert!(!scene_check(&strip(true), tilted));
    }

    #[test]
    fn a_lopsided_object_seen_from_opposite_sides_takes_its_centroid_with_a_tolerance() {
        // A 20 cm square rim, and a pan's handle running 20 cm out along +x from it.
        let rim: Vec<Point3<f64>> = (0..80)
            .map(|k| {
                let t = -0.1 + 0.2 * (k % 20) as f64 / 20.0;
                [
                    Point3::new(t, -0.1, 0.05),
                    Point3::new(t, 0.1, 0.05),
                    Point3::new(-0.1, t, 0.05),
                    Point3::new(0.1, t, 0.05),
                ][k / 20]
            })
            .collect();
        let handle: Vec<Point3<f64>> = (1..=40)
            .map(|k| Point3::new(0.1 + 0.005 * k as f64, 0.0, 0.05))
            .collect();
        let cloud = |points: Vec<Point3<f64>>| ObjectCloud {
            frame_id: "world".into(),
            normals: vec![Vector3::z(); points.len()],
            points,
            surface_centroid: None,
        };
        let symmetric = cloud(rim.clone());
        let pan = cloud(rim.iter().chain(&handle).copied().collect());
        let opposite = [Point3::new(1.0, 0.7, 0.8), Point3::new(-1.0, -0.8, 0.8)];
        let one_corner = [Point3::new(1.0, 0.7, 0.8), Point3::new(0.7, 1.0, 0.8)];
        let (centre, tolerance) = observed_centre(&pan, Some(0.0), &opposite);
        assert!((centre - pan.centroid()).norm() < 1e-12 && tolerance == CENTROID_TOLERANCE);
        // From one corner the centroid leans towards the cameras: the footprint's middle stays.
        let (centre, tolerance) = observed_centre(&pan, Some(0.0), &one_corner);
        assert!((centre.x - 0.1).abs() < 1e-9 && centre.y.abs() < 1e-9 && tolerance == 0.0);
        let (centre, tolerance) = observed_centre(&symmetric, Some(0.0), &opposite);
        assert!(centre.x.abs() < 1e-9 && centre.y.abs() < 1e-9 && tolerance == 0.0);
    }

    /// Two pinches 20 cm apart along x, each closing along y on a 1 cm thick bar: they resist
    /// torque about the x axis only through friction at 5 mm, so the load they hold falls fast
    /// as the centre of gravity moves off that axis.
    fn bar_pinches() -> [Contact; 4] {
        let c = |x: f64, y: f64, ny: f64| Contact {
            point: Point3::new(x, y, 0.0),
            normal: Vector3::new(0.0, ny, 0.0),
        };
        [
            c(0.1, 0.005, -1.0),
            c(0.1, -0.005, 1.0),
            c(-0.1, 0.005, -1.0),
            c(-0.1, -0.005, 1.0),
        ]
    }

    #[test]
    fn a_centre_tolerance_asks_for_the_load_over_the_whole_square() {
        let cloud = strip(true);
        let index = PointIndex::new(&cloud.points);
        let test = WrenchTest {
            external_force: Vector3::new(0.0, 0.0, -10.0),
            ..WrenchTest::DG16M
        };
        let contacts = bar_pinches();
        let mut scene = CloudScene::new(&cloud, &index, None);
        scene.centre = Point3::new(0.0, 0.0, -0.02);
        let at_centre = test.holds_at_least(&contacts, &scene.centre, 1.0).unwrap();
        assert_eq!(holds_over_centres(&test, &contacts, &scene, 1.0), Some(at_centre));

        let tolerance = 0.004;
        let scene = scene.with_centre_tolerance(tolerance);
        let centres: Vec<_> = scene.gravity_centres(&test.external_force).collect();
        assert_eq!(centres.len(), 5);
        for c in &centres[1..] {
            let d = c - scene.centre;
            // Corners of the square across gravity (z), at the estimate's height.
            assert!(d.z.abs() < 1e-12 && (d.x.abs() - tolerance).abs() < 1e-12);
            assert!((d.y.abs() - tolerance).abs() < 1e-12, "{d:?}");
        }
        let least = holds_over_centres(&test, &contacts, &scene, 1.0).expect("holds over 4 mm");
        assert!(
            least < 0.9 * at_centre,
            "offsets across the bar cost load: {least} vs {at_centre}"
        );
        // The centres holding a given load form a convex set (the load is quasi-concave in the
        // centre), so no point of the square holds less than the corners (within the solver's
        // accuracy).
        for (a, b) in [(0.0, 0.0), (0.5, -0.3), (-1.0, 0.2), (0.9, 0.9), (0.0, -1.0)] {
            let c = scene.centre + Vector3::new(a, b, 0.0) * tolerance;
            let load = test.holds_at_least(&contacts, &c, 1.0).unwrap();
            assert!(load >= least * (1.0 - 1e-6), "{load} < {least} at ({a}, {b})");
        }
        // Far enough off the bar's axis nothing holds, and the tolerance says so.
        let wide = CloudScene::new(&cloud, &index, None).with_centre_tolerance(0.05);
        assert_eq!(holds_over_centres(&test, &contacts, &wide, 1.0), None);
    }
}
