//! Verification on the observed cloud: jaw contacts, jaw width, friction cones, collision along
//! the approach, and the pair's wrench test. Every sampler's output goes through here before it
//! can be published.

use nalgebra::{Point3, Translation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::cloud::fusion::ContactNormalConfig;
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
use crate::reach::ArmConfig;
use crate::sampling::analytic::AnalyticConfig;

/// Parameters of the physical checks every published pair passes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VerificationConfig {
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
    /// ([`VerificationConfig::lift_acceleration`]).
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

fn default_min_closure_margin() -> f64 {
    0.001
}

impl VerificationConfig {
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

impl ContactNormalConfig {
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
    pub cloud: &'a ObjectCloud,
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

/// `tcp` backed off by `distance` along its approach (-z of the TCP frame).
pub fn backed_off(tcp: &Pose, distance: f64) -> Pose {
    tcp * Translation3::new(0.0, 0.0, -distance)
}

/// Why a single grasp was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GraspReject {
    /// The jaws do not close on the cloud with both pads (or the width is out of range).
    NoContact,
    /// A contact normal lies outside the friction cone of the closing axis.
    OutsideFrictionCone,
    /// The open gripper hits the cloud at the grasp or along its approach.
    Collision,
    /// The open gripper would go below the table top.
    BelowTable,
    /// Part of the open gripper, at the grasp or along its approach, or part of the space a pad
    /// crosses as the jaws close onto their contacts, is where no camera saw empty space
    /// (hidden behind what they saw, or outside their views), or a pad presses a face no camera
    /// saw from the pad's side ([`FreeSpace::sees_face`]).
    Unobserved,
    /// On a fused partial view, a contact's normal is not the same at the two scales of the
    /// contact-normal check ([`ContactNormalCheck`]): the surface there is not known well
    /// enough to trust a friction cone on it.
    UnsteadyNormal,
    /// The TCP is more than [`MAX_TCP_OFFSET`] off the middle between the pads' contacts along
    /// the closing axis. Both jaws close symmetrically about the TCP: one pad would touch first
    /// and push the object that far, and a pad whose contact lies past the TCP never touches.
    OffCentre,
}

impl GraspReject {
    /// How many reasons there are (the length of per-reason counters).
    pub const COUNT: usize = 7;

    /// The reason in a few words, for logs and summaries.
    pub fn describe(self) -> &'static str {
        match self {
            GraspReject::NoContact => "no two-pad contact within the opening",
            GraspReject::OutsideFrictionCone => "outside the friction cone",
            GraspReject::Collision => "collides on the approach",
            GraspReject::BelowTable => "below the table",
            GraspReject::Unobserved => "in unobserved space",
            GraspReject::UnsteadyNormal => "unsteady contact normal",
            GraspReject::OffCentre => "TCP off the jaws' middle",
        }
    }

    /// Every reason, in counter order.
    pub const ALL: [GraspReject; GraspReject::COUNT] = [
        GraspReject::NoContact,
        GraspReject::OutsideFrictionCone,
        GraspReject::Collision,
        GraspReject::BelowTable,
        GraspReject::Unobserved,
        GraspReject::UnsteadyNormal,
        GraspReject::OffCentre,
    ];
}

const _: () = assert!(GraspReject::OffCentre as usize + 1 == GraspReject::COUNT);

/// Farthest the TCP may lie from the middle between the two pads' contact planes, m: about
/// what a gripper's compliance and the arm's repeatability take up.
pub const MAX_TCP_OFFSET: f64 = 0.0015;

/// On a fused partial view, normals come from depth noise over one radius, and on parts
/// narrower than that radius (a 1.65 cm drone-frame arm under a 2 cm radius) they come out
/// tilted by as much as the faces are: the friction cones, and the wrench test, are then on
/// a surface that is not there. A pad contact counts only where the cloud's normal and the
/// PCA normals of the points within each of `radii` agree within `max_angle`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactNormalCheck {
    /// The two radii, m.
    pub radii: [f64; 2],
    /// Largest angle between any two of the three normals, rad (sign ignored).
    pub max_angle: f64,
}

impl ContactNormalCheck {
    /// Whether the normal at `contact` is the same at both scales and as the cloud's.
    pub fn steady(&self, scene: &CloudScene, contact: &Contact) -> bool {
        let at = |radius: f64| {
            let near = scene.index.within_any_order(&contact.point, radius);
            pca_normal(near.iter().map(|&i| scene.cloud.points[i]))
        };
        let cos = self.max_angle.cos();
        match (at(self.radii[0]), at(self.radii[1])) {
            (Some(a), Some(b)) => [a.dot(&b), a.dot(&contact.normal), b.dot(&contact.normal)]
                .iter()
                .all(|c| c.abs() >= cos),
            _ => false,
        }
    }
}

/// Spacing of the points checked for free space over the open gripper's boxes, m.
pub const FREE_SPACE_SAMPLE_SPACING: f64 = 0.005;

/// Points over the surfaces of the open gripper's three boxes swept along the approach by
/// `backoff` (each box grown by that much along -z: the union of its poses on the way in), at
/// most `spacing` apart, in the TCP frame; the fingers' first (they go closest to the object).
pub fn swept_gripper_samples(g: &Gripper, backoff: f64, spacing: f64) -> Vec<Point3<f64>> {
    let parts = g.parts(&Pose::identity(), g.max_opening());
    let mut out = Vec::new();
    for part in [&parts[1], &parts[2], &parts[0]] {
        let c = part.pose.translation.vector;
        let h = part.half_extents;
        let lo = [c.x - h.x, c.y - h.y, c.z - h.z - backoff.max(0.0)];
        let hi = [c.x + h.x, c.y + h.y, c.z + h.z];
        let steps: Vec<usize> = (0..3)
            .map(|i| (((hi[i] - lo[i]) / spacing).ceil() as usize).max(1))
            .collect();
        let at = |i: usize, k: usize| lo[i] + (hi[i] - lo[i]) * k as f64 / steps[i] as f64;
        for axis in 0..3 {
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            for side in [lo[axis], hi[axis]] {
                for i in 0..=steps[a] {
                    for j in 0..=steps[b] {
                        let mut p = [0.0; 3];
                        p[axis] = side;
                        p[a] = at(a, i);
                        p[b] = at(b, j);
                        out.push(Point3::from(p));
                    }
                }
            }
        }
    }
    out
}

/// Points of the space the two pads sweep as the jaws close from max opening onto their
/// contact planes (`planes`: the +y and the -y pad's plane, TCP-frame y), at most `spacing`
/// apart over each pad face, in layers from its open position down to `stop` short of its
/// contact; TCP frame.
///
/// A pad that stops on a surface some camera saw from the pad's own side has crossed seen-empty
/// space. One that stops on the back of a surface seen from the other side (the cloud's points
/// are all the cameras returned, so a pad on an unseen side meets the seen face from behind)
/// crossed hidden space: the real surface on its side may be anywhere in it (a 2 cm bar seen
/// from above and one side gave cloud contacts 1 cm apart and a pair that held 1.2-1.5 times
/// its weight on the cloud and none on the mesh). The last layer must come close to the contact:
/// on a rod thinner than twice the free-space margin plus `stop`, a pad stopping on the seen
/// flank of its upper half has risen through the hidden lower half within that distance of its
/// plane (a drone frame's 18 mm arms).
pub fn pad_travel_samples(g: &Gripper, planes: [f64; 2], spacing: f64, stop: f64) -> Vec<Point3<f64>> {
    let (half_w, half_l, open) = (0.5 * g.pad_width(), 0.5 * g.pad_length(), 0.5 * g.max_opening());
    let grid = |half: f64| {
        let n = ((2.0 * half / spacing).ceil() as usize).max(1);
        (0..=n).map(move |k| -half + 2.0 * half * k as f64 / n as f64)
    };
    let mut out = Vec::new();
    for (plane, side) in [(planes[0], 1.0), (planes[1], -1.0)] {
        // Distance the pad travels from its open position to `stop` before its plane.
        let travel = open - side * plane - stop;
        if travel <= 0.0 {
            continue;
        }
        let layers = (travel / spacing).ceil() as usize;
        for k in 0..=layers {
            let y = side * (open - travel * k as f64 / layers as f64);
            for x in grid(half_w) {
                for z in grid(half_l) {
                    out.push(Point3::new(x, y, z));
                }
            }
        }
    }
    out
}

/// Closes gripper `g` at `tcp` on the cloud and checks the grasp: both pads touch, the width is
/// within the gripper's range, the open gripper stays above the table and clear of the cloud at
/// the grasp and along its approach, and, when the scene has a free-space model, in space some
/// camera saw empty at the grasp and along its approach, with the pads' travel onto their
/// contacts seen empty too ([`pad_travel_samples`]) and the faces they press seen from the pads'
/// side ([`FreeSpace::sees_face`]). With `antipodal_cone` (half-angle, rad) both contact normals
/// must also lie within it of the closing axis; without it the pair's wrench test alone judges the
/// contacts, which is all a dual-arm grasp needs (one gripper need not hold the object alone).
pub fn grasp_on_cloud(
    scene: &CloudScene,
    g: &Gripper,
    tcp: &Pose,
    antipodal_cone: Option<f64>,
    margin: f64,
    approach: &AnalyticConfig,
) -> Result<Grasp, GraspReject> {
    let reach = PadReach::around(g, &Point3::from(tcp.translation.vector), scene.index);
    grasp_within_reach(scene, g, tcp, &reach, antipodal_cone, margin, approach)
}

/// [`grasp_on_cloud`] with the cloud points within the pads' reach of the TCP already gathered
/// ([`PadReach`]): grasps that only turn about one TCP position share them.
///
/// Panics if `tcp` is not within `reach`'s slack of its centre ([`PadReach::covers`]).
pub fn grasp_within_reach(
    scene: &CloudScene,
    g: &Gripper,
    tcp: &Pose,
    reach: &PadReach,
    antipodal_cone: Option<f64>,
    margin: f64,
    approach: &AnalyticConfig,
) -> Result<Grasp, GraspReject> {
    let backoff = approach.backoff_distance.max(0.0);
    // The table first: a few products, where closing the jaws walks the points between them.
    if !approach_clear_of_table(scene, g, tcp, backoff, margin) {
        return Err(GraspReject::BelowTable);
    }
    let jaws = centred_jaws(scene, g, tcp, reach, antipodal_cone)?;
    clear_of_cloud(scene, g, tcp, backoff, margin)?;
    if let Some(check) = &scene.contact_normals {
        if !jaws.contacts.iter().all(|c| check.steady(scene, c)) {
            return Err(GraspReject::UnsteadyNormal);
        }
    }
    if let Some(free) = scene.free_space {
        seen_free(free, g, tcp, &jaws, backoff)?;
    }
    Ok(Grasp {
        tcp: *tcp,
        width: jaws.width,
        contacts: jaws.contacts,
    })
}

/// The jaws closed at `tcp` on the points within `reach`: both pads touch, about the TCP's
/// middle, and with `antipodal_cone` both contact normals within it of the closing axis.
fn centred_jaws(
    scene: &CloudScene,
    g: &Gripper,
    tcp: &Pose,
    reach: &PadReach,
    antipodal_cone: Option<f64>,
) -> Result<JawContacts, GraspReject> {
    let jaws = close_within_reach(g, tcp, scene.cloud, reach).map_err(|_| GraspReject::NoContact)?;
    if jaws.offset.abs() > MAX_TCP_OFFSET {
        return Err(GraspReject::OffCentre);
    }
    let closing = tcp.rotation * Vector3::y();
    if let Some(cos_cone) = antipodal_cone.map(f64::cos) {
        if jaws
            .contacts
            .iter()
            .any(|c| c.normal.dot(&closing).abs() < cos_cone)
        {
            return Err(GraspReject::OutsideFrictionCone);
        }
    }
    Ok(jaws)
}

/// That the open gripper clears the cloud by `margin` at `tcp` and along its approach from
/// `backoff` back: a collision otherwise.
fn clear_of_cloud(
    scene: &CloudScene,
    g: &Gripper,
    tcp: &Pose,
    backoff: f64,
    margin: f64,
) -> Result<(), GraspReject> {
    // Samples only bound the surface to within about half their spacing: a gripper part can
    // cut a surface between them. Growing the margin by that much keeps "clear of the cloud"
    // meaning clear of the surface it samples.
    let cloud_margin = margin + 0.5 * scene.spacing;
    // Most grasps that fail, fail at the grasp itself: test it first against the points near
    // each part (a ball about the part holding every point within the margin of it), which
    // are far fewer than those near the whole swept gripper.
    let at_grasp: Vec<Point3<f64>> = g
        .parts(tcp, g.max_opening())
        .iter()
        .flat_map(|part| {
            let centre = Point3::from(part.pose.translation.vector);
            scene
                .index
                .within_any_order(&centre, part.half_extents.norm() + cloud_margin)
        })
        .map(|i| scene.cloud.points[i])
        .collect();
    if gripper_hits_cloud(g, tcp, g.max_opening(), &at_grasp, cloud_margin) {
        return Err(GraspReject::Collision);
    }
    // Every pose along the approach is within half of it from the middle one: one ball there
    // holds whatever the swept gripper could touch.
    if backoff > 0.0 {
        let middle = backed_off(tcp, 0.5 * backoff);
        let reach = gripper_reach_radius(g) + 0.5 * backoff + margin + scene.spacing;
        let near: Vec<Point3<f64>> = scene
            .index
            .within_any_order(&middle.translation.vector.into(), reach)
            .into_iter()
            .map(|i| scene.cloud.points[i])
            .collect();
        if swept_gripper_hits_cloud(g, tcp, g.max_opening(), backoff, &near, cloud_margin) {
            return Err(GraspReject::Collision);
        }
    }
    Ok(())
}

/// That the cameras saw what the grasp needs seen: the faces the pads press, from the pads'
/// side, and empty space where the open gripper goes along its approach and where the pads
/// travel onto their contacts. Unobserved otherwise.
fn seen_free(
    free: &FreeSpace,
    g: &Gripper,
    tcp: &Pose,
    jaws: &JawContacts,
    backoff: f64,
) -> Result<(), GraspReject> {
    // A pad's free travel ends at the surface it meets; that surface must itself be one a
    // camera looked at from the pad's side. Seen from the other side only, it is the back of
    // what was seen (an arm's underside under its seen top and flanks), and where the real
    // face is, within the margin, is a guess. Two lookups: before the thousands of samples
    // of the gripper and its pads' travel.
    let closing = tcp.rotation * Vector3::y();
    let outward = [closing, -closing];
    if !jaws
        .contacts
        .iter()
        .zip(&outward)
        .all(|(c, out)| free.sees_face(&c.point, out))
    {
        return Err(GraspReject::Unobserved);
    }
    let unseen = |samples: Vec<Point3<f64>>| samples.iter().any(|q| !free.is_known_free(&(tcp * q)));
    let to_tcp = tcp.inverse();
    let planes = jaws.contacts.map(|c| (to_tcp * c.point).y);
    // The open gripper first: the pads' travel is only sampled when it was seen free.
    if unseen(swept_gripper_samples(g, backoff, FREE_SPACE_SAMPLE_SPACING))
        || unseen(pad_travel_samples(
            g,
            planes,
            FREE_SPACE_SAMPLE_SPACING,
            free.travel_stop,
        ))
    {
        return Err(GraspReject::Unobserved);
    }
    Ok(())
}

/// Whether the open gripper stays `margin` above the table (when the scene has one) on its
/// straight approach from `backoff` back to `tcp`: its lowest point on the way is at one end.
pub fn approach_clear_of_table(
    scene: &CloudScene,
    g: &Gripper,
    tcp: &Pose,
    backoff: f64,
    margin: f64,
) -> bool {
    scene.table_z.is_none_or(|z| {
        [0.0, backoff]
            .iter()
            .all(|&d| lowest_point(g, &backed_off(tcp, d)) >= z + margin)
    })
}

/// The lowest world z of the open gripper at `tcp`.
pub fn lowest_point(g: &Gripper, tcp: &Pose) -> f64 {
    g.parts(tcp, g.max_opening())
        .iter()
        .map(|part| {
            // A box's lowest corner: its centre minus the half extents projected on z.
            let r = part.pose.rotation.to_rotation_matrix();
            let h = part.half_extents;
            let reach = (0..3).map(|i| (r[(2, i)] * h[i]).abs()).sum::<f64>();
            part.pose.translation.vector.z - reach
        })
        .fold(f64::INFINITY, f64::min)
}

/// Small TCP displacements a pair must tolerate: 2 mm along the TCP's x and z (the closing axis
/// y is free: the jaws centre themselves) and 8 degrees about x and z.
const PERTURBATIONS: [([f64; 3], [f64; 3]); 8] = [
    ([0.002, 0.0, 0.0], [0.0; 3]),
    ([-0.002, 0.0, 0.0], [0.0; 3]),
    ([0.0, 0.0, 0.002], [0.0; 3]),
    ([0.0, 0.0, -0.002], [0.0; 3]),
    ([0.0; 3], [0.14, 0.0, 0.0]),
    ([0.0; 3], [-0.14, 0.0, 0.0]),
    ([0.0; 3], [0.0, 0.0, 0.14]),
    ([0.0; 3], [0.0, 0.0, -0.14]),
];

/// Whether the pair still holds the object when either gripper lands slightly off its pose.
///
/// Contacts on rounded rims or near edges change a lot with a millimetre of pose error, so a pair
/// that only holds at its exact pose would fail on the real object. Each gripper is re-closed on
/// the cloud at each displaced pose (the other held fixed) and the wrench test re-run.
pub fn holds_when_displaced(
    pair: [&Grasp; 2],
    grippers: [&Gripper; 2],
    scene: &CloudScene,
    test: &WrenchTest,
) -> bool {
    // Forces holding the weight at the exact pose, one set per gravity centre: most displaced
    // contacts are still held by them, squeezed and corrected, which proves it without a SOCP.
    let exact = pair_contacts(&pair[0].contacts, &pair[1].contacts);
    let centres: Vec<Point3<f64>> = scene.gravity_centres(&test.external_force).collect();
    let witnesses: Vec<HoldingForces> = centres
        .iter()
        .map(|centre| {
            test.holding_forces(&exact, centre, 1.0)
                .map(|(_, forces)| forces)
                .unwrap_or_default()
        })
        .collect();
    for moved in 0..2 {
        for (dt, dr) in PERTURBATIONS {
            let delta = Pose::from_parts(
                Translation3::new(dt[0], dt[1], dt[2]),
                nalgebra::UnitQuaternion::from_scaled_axis(Vector3::from(dr)),
            );
            let tcp = pair[moved].tcp * delta;
            let Ok(jaws) = close_on_indexed_cloud(grippers[moved], &tcp, scene.cloud, scene.index) else {
                return false;
            };
            let other = pair[1 - moved];
            let contacts = if moved == 0 {
                pair_contacts(&jaws.contacts, &other.contacts)
            } else {
                pair_contacts(&other.contacts, &jaws.contacts)
            };
            let held = centres
                .iter()
                .zip(&witnesses)
                .all(|(centre, witness)| test.holds_near(&contacts, centre, witness));
            if !held {
                return false;
            }
        }
    }
    true
}

/// The verdict on a pair of verified single grasps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PairVerdict {
    /// The two open grippers would touch each other.
    GrippersCollide,
    /// The four pad contacts hold at least the asked multiple of the weight: this many times.
    Holds(f64),
    /// The grippers would hold it, but the arms cannot carry it: `[k]` is true where arm `k`'s
    /// carry bound alone refuses the pair (both false: only the two bounds together do).
    ArmsCannotCarry([bool; 2]),
    /// They do not.
    Fails,
}

/// Checks a pair: the grippers keep `margin` from each other, then the dual-arm wrench test on
/// the four pad contacts with gravity at the scene's centre (and, with a centre tolerance, at
/// the corners around it: [`holds_over_centres`]), asking for `min_load` (at least 1) times the
/// weight with the arms carrying at most their payload of the weight itself; the load reported
/// is the smallest over those centres. A pair the grippers hold but an arm cannot carry is
/// [`PairVerdict::ArmsCannotCarry`].
pub fn verify_pair(
    pair: [&Grasp; 2],
    grippers: [&Gripper; 2],
    scene: &CloudScene,
    test: &WrenchTest,
    margin: f64,
    min_load: f64,
) -> PairVerdict {
    let [a, b] = pair;
    let [ga, gb] = grippers;
    if grippers_collide(ga, &a.tcp, ga.max_opening(), gb, &b.tcp, gb.max_opening(), margin) {
        return PairVerdict::GrippersCollide;
    }
    let contacts = pair_contacts(&a.contacts, &b.contacts);
    // `min_load` covers what the cloud gets wrong about the contacts; the arms' payloads are
    // rated limits on the load itself, so they are not asked to carry that margin as well.
    let test = &test.with_carry_scaled(min_load);
    let holds = |t: &WrenchTest| holds_over_centres(t, &contacts, scene, min_load);
    // The grippers' own test first: most pairs fail it, and only those passing it can have
    // been refused by an arm (the carry bounds only take admissible forces away).
    let grips_only = test.without_carry();
    if grips_only == *test {
        return holds(test).map_or(PairVerdict::Fails, PairVerdict::Holds);
    }
    if holds(&grips_only).is_none() {
        return PairVerdict::Fails;
    }
    match holds(test) {
        Some(load) => PairVerdict::Holds(load),
        None => PairVerdict::ArmsCannotCarry([0, 1].map(|k| holds(&test.with_carry_of(k)).is_none())),
    }
}

/// The wrench test of lifting `mass` kg in this cell: the configured friction and lift, each
/// gripper's grip force, and what each arm carries beyond its gripper
/// (`arms[].payload - arms[].gripper.mass`).
pub fn cell_wrench_test(arms: &[ArmConfig], v: &VerificationConfig, mass: f64) -> WrenchTest {
    let limits = [0, 1].map(|k| HandLimits {
        grip_force: arms[k].gripper.grip_force,
        carry_force: arms[k].carry_force(v.gravity),
    });
    WrenchTest::for_hands(v.friction, v.lift_force(mass), limits)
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
