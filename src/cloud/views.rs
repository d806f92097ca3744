//! What the cameras saw: a free-space model for verification on partial views.
//!
//! A camera that returns a depth along a direction has seen that everything in front of that
//! depth is empty; what lies behind it, and along directions with no return, it has not seen.
//! [`DepthView`] keeps, per camera, the nearest observed depth along each viewing direction, in
//! a grid over the tangent-plane coordinates `x/z`, `y/z` of its optical frame with bins of a
//! fixed angle. It needs no intrinsics, so it works with any PointCloud2: the grid is built from
//! the camera's own points (all of them, table and background included, before any voxel grid),
//! and the camera's optical-frame pose in the world (after the ICP correction) maps world points
//! into it. [`FreeSpace`] holds every camera's view: a world point is *known free* when some
//! camera saw it in front of, or at (within the margin), the surface it observed along that
//! direction.
//!
//! A bin keeps the nearest of the depths that fall in it, so at depth edges (an object's
//! silhouette against the table) the background behind the edge counts as hidden: the model errs
//! towards "not seen".

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::geometry::Pose;

/// The free-space model of the cameras' views (`cloud::views`): on a fused cloud, every single
/// grasp's open gripper, at the grasp and along its approach back-off, and the space its pads
/// cross closing onto their contacts, must lie where some camera saw empty space.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FreeSpaceParams {
    /// Check grasps planned on fused camera clouds against the views (false: unseen space
    /// counts as free, as on a complete cloud).
    pub check: bool,
    /// Angle of a view's direction bins, rad: at least the camera's pixel pitch (a D455 at
    /// 848 x 480: 0.13 deg; decimated by 2: 0.26 deg), or bins between pixels stay empty.
    pub bin_angle: f64,
    /// Depth within this of an observed surface counts as at it, m: depth noise, and each
    /// bin's nearest of several noisy depths, put observed surfaces nearer than they are.
    pub margin: f64,
    /// A closing pad's travel must be seen empty up to this short of its contact, m.
    pub travel_stop: f64,
    /// A pad may press only a face some camera saw, from the pad's side, within this angle of
    /// the face's outward direction (towards the pad), rad: the underside of a part seen from
    /// above is where no camera looked, whatever the free-space margin lets through.
    pub face_angle: f64,
}

impl Default for FreeSpaceParams {
    fn default() -> Self {
        FreeSpaceParams {
            check: true,
            bin_angle: 0.4f64.to_radians(),
            margin: 0.01,
            travel_stop: 0.003,
            face_angle: 80f64.to_radians(),
        }
    }
}

/// Points whose tangent-plane coordinate exceeds this (about 76 deg off the optical axis) are
/// left out of a view: no depth camera sees that wide, and they would only grow the grid.
const MAX_TANGENT: f64 = 4.0;

/// Largest number of bins a view holds; a finer bin angle is coarsened to fit.
const MAX_BINS: usize = 4_000_000;

/// How one camera saw a world point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Visibility {
    /// In front of the nearest surface the camera observed along its direction.
    Free,
    /// Within the margin of that surface.
    Surface,
    /// Behind it by more than the margin: hidden by what the camera saw.
    Occluded,
    /// Outside the field of view, behind the camera, or along a direction with no return.
    Unseen,
}

impl Visibility {
    /// True for `Free` and `Surface`: the camera saw that nothing is there (beyond the surface
    /// itself, which the cloud carries and the collision check keeps the gripper from).
    pub fn is_known_free(self) -> bool {
        matches!(self, Visibility::Free | Visibility::Surface)
    }
}

/// One camera's nearest observed depth per viewing direction.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthView {
    /// The camera's frame id.
    pub frame_id: String,
    /// The camera's optical frame in the world (x right, y down, z forward).
    pose: Pose,
    /// `pose` inverted: world to optical frame.
    to_camera: Pose,
    /// Bin edge in tangent-plane units (`tan` of the bin angle).
    bin: f64,
    /// Tangent-plane coordinates of the grid's first bin corner.
    origin: [f64; 2],
    /// Bins along x/z and along y/z.
    size: [usize; 2],
    /// Nearest optical depth per bin (row-major over y/z), m; infinity where nothing returned.
    depth: Vec<f32>,
}

/// The tangent-plane coordinates `x/z`, `y/z` of an optical-frame point: one function for the
/// binning and the lookup, so a point lands in the bin it was put in.
#[inline]
fn tangent(p: &Point3<f64>) -> (f64, f64) {
    let inverse = 1.0 / p.z;
    (p.x * inverse, p.y * inverse)
}

/// A camera point's tangent-plane coordinates and depth, `None` for a point a view ignores
/// (not finite, at or behind the origin, or wider than `MAX_TANGENT`).
#[inline]
fn direction(p: &Point3<f64>) -> Option<(f64, f64, f64)> {
    let usable = p.z > 1e-6 && p.coords.iter().all(|c| c.is_finite());
    let (u, v) = tangent(p);
    (usable && u.abs() <= MAX_TANGENT && v.abs() <= MAX_TANGENT).then_some((u, v, p.z))
}

/// The tangent-plane extent of a camera's points: the first of the two passes that build a
/// [`DepthView`], which fusion folds into its own pass over every camera point (a capture has
/// ~250,000, and reading them costs more than the arithmetic).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewBounds {
    lo: [f64; 2],
    hi: [f64; 2],
}

impl Default for ViewBounds {
    fn default() -> Self {
        ViewBounds {
            lo: [f64::INFINITY; 2],
            hi: [f64::NEG_INFINITY; 2],
        }
    }
}

impl ViewBounds {
    /// The extent of `points` (in the camera's optical frame).
    pub fn of(points: &[Point3<f64>]) -> Self {
        let mut bounds = ViewBounds::default();
        for p in points {
            bounds.include(p);
        }
        bounds
    }

    /// Grows the extent to the optical-frame point `p` (when a view would use it).
    #[inline]
    pub fn include(&mut self, p: &Point3<f64>) {
        if let Some((u, v, _)) = direction(p) {
            self.lo = [self.lo[0].min(u), self.lo[1].min(v)];
            self.hi = [self.hi[0].max(u), self.hi[1].max(v)];
        }
    }

    /// True when no point was included.
    fn is_empty(&self) -> bool {
        self.lo[0] > self.hi[0]
    }
}

impl DepthView {
    /// The view of a camera from its points in its own optical frame, with its optical-frame
    /// pose in the world and the bin angle (rad). Non-finite points and points at or behind
    /// the camera's origin are ignored.
    pub fn from_camera_points(
        frame_id: &str,
        points: &[Point3<f64>],
        pose: &Pose,
        bin_angle: f64,
    ) -> DepthView {
        DepthView::from_bounded_points(frame_id, points, &ViewBounds::of(points), pose, bin_angle)
    }

    /// [`DepthView::from_camera_points`] with the points' extent already known (`bounds` must
    /// be `ViewBounds::of(points)`).
    pub fn from_bounded_points(
        frame_id: &str,
        points: &[Point3<f64>],
        bounds: &ViewBounds,
        pose: &Pose,
        bin_angle: f64,
    ) -> DepthView {
        let mut bin = bin_angle.clamp(1e-5, 0.5).tan();
        let (lo, hi) = (bounds.lo, bounds.hi);
        let mut view = DepthView {
            frame_id: frame_id.to_string(),
            pose: *pose,
            to_camera: pose.inverse(),
            bin,
            origin: [0.0, 0.0],
            size: [0, 0],
            depth: Vec::new(),
        };
        if bounds.is_empty() {
            return view;
        }
        let cells = |bin: f64| {
            [
                ((hi[0] - lo[0]) / bin).floor() as usize + 1,
                ((hi[1] - lo[1]) / bin).floor() as usize + 1,
            ]
        };
        while cells(bin)[0].saturating_mul(cells(bin)[1]) > MAX_BINS {
            bin *= 2.0;
        }
        let size = cells(bin);
        let mut depth = vec![f32::INFINITY; size[0] * size[1]];
        let per_bin = 1.0 / bin;
        for (u, v, z) in points.iter().filter_map(direction) {
            let col = (((u - lo[0]) * per_bin) as usize).min(size[0] - 1);
            let row = (((v - lo[1]) * per_bin) as usize).min(size[1] - 1);
            let d = &mut depth[row * size[0] + col];
            *d = d.min(z as f32);
        }
        view.bin = bin;
        view.origin = lo;
        view.size = size;
        view.depth = depth;
        view
    }

    /// The view of a camera from its points in the world frame (they are taken back into its
    /// optical frame by `pose`).
    pub fn from_world_points(
        frame_id: &str,
        points: &[Point3<f64>],
        pose: &Pose,
        bin_angle: f64,
    ) -> DepthView {
        let to_camera = pose.inverse();
        let local: Vec<Point3<f64>> = points.iter().map(|p| to_camera * p).collect();
        DepthView::from_camera_points(frame_id, &local, pose, bin_angle)
    }

    /// The camera's optical frame in the world.
    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    /// Moves the camera (the grid stays in its optical frame): for a pose ICP refined after the
    /// view was built.
    pub fn set_pose(&mut self, pose: &Pose) {
        self.pose = *pose;
        self.to_camera = pose.inverse();
    }

    /// Bin edge in tangent-plane units.
    pub fn bin(&self) -> f64 {
        self.bin
    }

    /// The nearest observed optical depth along the direction of the optical-frame point `q`
    /// (None: outside the grid or no return).
    fn nearest_depth(&self, q: &Point3<f64>) -> Option<f64> {
        if q.z <= 1e-6 || self.depth.is_empty() {
            return None;
        }
        // The same arithmetic as the binning (`tangent`, then times `1 / bin`).
        let ((x, y), per_bin) = (tangent(q), 1.0 / self.bin);
        let (u, v) = ((x - self.origin[0]) * per_bin, (y - self.origin[1]) * per_bin);
        if !(u >= 0.0 && v >= 0.0) {
            return None;
        }
        let (col, row) = (u as usize, v as usize);
        if col >= self.size[0] || row >= self.size[1] {
            return None;
        }
        let d = self.depth[row * self.size[0] + col];
        d.is_finite().then_some(d as f64)
    }

    /// How this camera saw the world point `p`, with `margin` (m) of depth around the observed
    /// surface counted as at it.
    pub fn classify(&self, p: &Point3<f64>, margin: f64) -> Visibility {
        let q = self.to_camera * p;
        match self.nearest_depth(&q) {
            None => Visibility::Unseen,
            Some(d) if q.z < d - margin => Visibility::Free,
            Some(d) if q.z <= d + margin => Visibility::Surface,
            Some(_) => Visibility::Occluded,
        }
    }
}

/// Every camera's view of the scene, with the depth margin around observed surfaces.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeSpace {
    /// One view per camera.
    pub views: Vec<DepthView>,
    /// Depth within this of an observed surface counts as at it, m (depth noise and the bins'
    /// nearest-of-several depth make observed surfaces a few millimetres nearer than they are).
    pub margin: f64,
    /// A closing pad's travel must be seen empty up to this short of its contact, m
    /// (`verify::pad_travel_samples`).
    pub travel_stop: f64,
    /// A pad may press only a face some camera saw from the pad's side, at most this far
    /// (rad) from the face's outward direction ([`FreeSpace::sees_face`]); `None`: any face.
    pub face_angle: Option<f64>,
}

impl FreeSpace {
    /// The free-space model of `views`.
    pub fn new(views: Vec<DepthView>, margin: f64, travel_stop: f64) -> FreeSpace {
        FreeSpace {
            views,
            margin,
            travel_stop,
            face_angle: None,
        }
    }

    /// The model with pads allowed only on faces seen within `angle` (rad) of their outward
    /// direction (`None`: on any face).
    pub fn with_face_angle(self, angle: Option<f64>) -> FreeSpace {
        FreeSpace {
            face_angle: angle,
            ..self
        }
    }

    /// Whether some camera saw the surface at `p` (free or at its observed surface there, not
    /// hidden) from within the face angle of `outward`, the direction from the surface towards
    /// the pad that presses it. True when the face angle is off.
    pub fn sees_face(&self, p: &Point3<f64>, outward: &Vector3<f64>) -> bool {
        let Some(angle) = self.face_angle else {
            return true;
        };
        let cos = angle.cos();
        self.views.iter().any(|v| {
            let to_camera = (Point3::from(v.pose.translation.vector) - p).normalize();
            to_camera.dot(outward) >= cos && v.classify(p, self.margin).is_known_free()
        })
    }

    /// How each camera saw `p`, in view order.
    pub fn classify(&self, p: &Point3<f64>) -> Vec<Visibility> {
        self.views.iter().map(|v| v.classify(p, self.margin)).collect()
    }

    /// True when some camera saw `p` free or at the surface it observed.
    pub fn is_known_free(&self, p: &Point3<f64>) -> bool {
        self.views
            .iter()
            .any(|v| v.classify(p, self.margin).is_known_free())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    /// A camera at (0, 0, 1) looking down -z (optical z = world -z), seeing the plane z = 0
    /// over x, y in [-0.5, 0.5] except a box top at z = 0.2 over x, y in [-0.1, 0.1].
    fn scene() -> (Pose, Vec<Point3<f64>>) {
        let pose = Pose::from_parts(
            Translation3::new(0.0, 0.0, 1.0),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        let mut world = Vec::new();
        for i in -100..=100 {
            for j in -100..=100 {
                let (x, y) = (i as f64 * 0.005, j as f64 * 0.005);
                let z = if x.abs() <= 0.1 && y.abs() <= 0.1 {
                    0.2
                } else {
                    0.0
                };
                world.push(Point3::new(x, y, z));
            }
        }
        (pose, world)
    }

    #[test]
    fn points_are_free_in_front_at_the_surface_and_hidden_behind() {
        let (pose, world) = scene();
        let view = DepthView::from_world_points("cam", &world, &pose, 0.5f64.to_radians());
        let m = 0.005;
        assert_eq!(view.classify(&Point3::new(0.0, 0.0, 0.5), m), Visibility::Free);
        assert_eq!(view.classify(&Point3::new(0.3, 0.3, 0.1), m), Visibility::Free);
        assert_eq!(view.classify(&Point3::new(0.0, 0.0, 0.2), m), Visibility::Surface);
        assert_eq!(
            view.classify(&Point3::new(0.3, 0.3, 0.001), m),
            Visibility::Surface
        );
        // Under the box top: hidden.
        assert_eq!(
            view.classify(&Point3::new(0.0, 0.0, 0.1), m),
            Visibility::Occluded
        );
        // Below the table: hidden.
        assert_eq!(
            view.classify(&Point3::new(0.3, 0.3, -0.05), m),
            Visibility::Occluded
        );
        // Outside what it saw, and behind the camera.
        assert_eq!(view.classify(&Point3::new(2.0, 0.0, 0.0), m), Visibility::Unseen);
        assert_eq!(view.classify(&Point3::new(0.0, 0.0, 1.5), m), Visibility::Unseen);
    }

    #[test]
    fn a_second_camera_frees_what_the_first_could_not_see() {
        let (pose, world) = scene();
        let above = DepthView::from_world_points("above", &world, &pose, 0.5f64.to_radians());
        // The same scene from a camera at +x, looking along -x: it sees the box's +x side.
        let side_pose = Pose::from_parts(
            Translation3::new(1.0, 0.0, 0.1),
            UnitQuaternion::face_towards(&Vector3::new(-1.0, 0.0, 0.0), &Vector3::new(0.0, 0.0, -1.0)),
        );
        let mut side_points = Vec::new();
        for j in -40..=40 {
            for k in 0..=40 {
                side_points.push(Point3::new(0.1, j as f64 * 0.005, k as f64 * 0.005));
            }
        }
        let side = DepthView::from_world_points("side", &side_points, &side_pose, 0.5f64.to_radians());
        // Beside the box at +x, low: hidden from above by nothing (free), and free from the side.
        let beside = Point3::new(0.15, 0.0, 0.05);
        // Just inside the box's +x face: hidden from both.
        let inside = Point3::new(0.05, 0.0, 0.05);
        let free = FreeSpace::new(vec![above.clone()], 0.005, 0.003);
        assert!(free.is_known_free(&beside));
        assert!(!free.is_known_free(&inside));
        let both = FreeSpace::new(vec![above, side], 0.005, 0.003);
        assert!(!both.is_known_free(&inside));
        assert_eq!(
            both.classify(&inside),
            vec![Visibility::Occluded, Visibility::Occluded]
        );
        // Behind the box's top but seen by the side camera in front of the +x face.
        let hidden_from_above = Point3::new(0.099, 0.0, 0.1);
        assert_eq!(
            both.classify(&hidden_from_above),
            vec![Visibility::Occluded, Visibility::Surface]
        );
        assert!(both.is_known_free(&hidden_from_above));
    }

    #[test]
    fn a_face_counts_as_seen_only_from_its_own_side_and_not_hidden() {
        let (pose, world) = scene();
        let above = DepthView::from_world_points("above", &world, &pose, 0.5f64.to_radians());
        let free = FreeSpace::new(vec![above], 0.005, 0.003);
        let top = Point3::new(0.0, 0.0, 0.2);
        let tilted = |deg: f64| {
            let a = deg.to_radians();
            Vector3::new(a.sin(), 0.0, a.cos())
        };
        // Without a face angle every face counts (the model as built by hand).
        assert!(free.sees_face(&top, &-Vector3::z()));
        let faces = free.with_face_angle(Some(80f64.to_radians()));
        // The box top, pressed from above: the camera straight above looks at it square on.
        assert!(faces.sees_face(&top, &Vector3::z()));
        // Its underside (a pad pushing up): the camera is on the other side.
        assert!(!faces.sees_face(&top, &-Vector3::z()));
        // A face turned 75 deg from the camera still counts at 80; one turned 85 does not.
        assert!(faces.sees_face(&top, &tilted(75.0)));
        assert!(!faces.sees_face(&top, &tilted(85.0)));
        // The table under the box faces the camera but is hidden by the box top.
        assert!(!faces.sees_face(&Point3::new(0.0, 0.0, 0.0), &Vector3::z()));
        assert!(faces.sees_face(&Point3::new(0.3, 0.3, 0.0), &Vector3::z()));
    }

    #[test]
    fn a_moved_camera_moves_its_view() {
        let (pose, world) = scene();
        let mut view = DepthView::from_world_points("cam", &world, &pose, 0.5f64.to_radians());
        let shift = Pose::from_parts(Translation3::new(0.0, 0.0, 0.1), UnitQuaternion::identity());
        view.set_pose(&(shift * pose));
        // The table now reads as 0.1 m higher.
        assert_eq!(
            view.classify(&Point3::new(0.3, 0.3, 0.1), 0.005),
            Visibility::Surface
        );
        assert_eq!(
            view.classify(&Point3::new(0.3, 0.3, 0.05), 0.005),
            Visibility::Occluded
        );
    }
}
