//! The arms' bodies as parry primitives, and the clearance between two arms.
//!
//! parry 0.31 works in glam types (f32); poses are built in nalgebra and converted here, once per
//! query. Each part carries a bounding sphere so that the many far-apart pairs of two arms cost
//! one distance between centres instead of a GJK run.

use nalgebra::{UnitQuaternion, Vector3};
use parry3d::math::{Pose as ParryPose, Rotation as ParryRotation, Vector as ParryVector};
use parry3d::shape::{Ball, Capsule, Cuboid, Cylinder, Shape};

use super::kinematics::Frames;
use crate::geometry::Pose;

/// The frame a body part moves with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Attachment {
    /// The arm base (the URDF root link).
    Base,
    /// The frame of joint `i` (0-based), after its rotation.
    Joint(usize),
    /// The tool point (TCP).
    Tool,
}

/// A convex primitive in parry's conventions (cylinders and capsules along y).
#[derive(Debug, Clone)]
pub(crate) enum Primitive {
    Ball(Ball),
    Cuboid(Cuboid),
    Cylinder(Cylinder),
    Capsule(Capsule),
}

impl Primitive {
    fn shape(&self) -> &dyn Shape {
        match self {
            Primitive::Ball(s) => s,
            Primitive::Cuboid(s) => s,
            Primitive::Cylinder(s) => s,
            Primitive::Capsule(s) => s,
        }
    }

    /// Radius of a sphere about the shape's origin that contains it.
    fn bounding_radius(&self) -> f64 {
        let r = match self {
            Primitive::Ball(s) => s.radius,
            Primitive::Cuboid(s) => s.half_extents.length(),
            Primitive::Cylinder(s) => s.half_height.hypot(s.radius),
            Primitive::Capsule(s) => s.half_height() + s.radius,
        };
        f64::from(r)
    }
}

/// One rigid piece of an arm: a primitive at `offset` in the frame it is attached to.
#[derive(Debug, Clone)]
pub(crate) struct BodyPart {
    /// Link (or gripper) the part belongs to, for messages.
    pub link: String,
    pub attachment: Attachment,
    pub offset: Pose,
    pub primitive: Primitive,
    bound: f64,
}

impl BodyPart {
    pub fn new(link: String, attachment: Attachment, offset: Pose, primitive: Primitive) -> Self {
        let bound = primitive.bounding_radius();
        BodyPart {
            link,
            attachment,
            offset,
            primitive,
            bound,
        }
    }
}

/// A part placed in the world at one configuration.
pub(crate) struct PlacedPart<'a> {
    link: &'a str,
    pose: ParryPose,
    centre: Vector3<f64>,
    bound: f64,
    shape: &'a dyn Shape,
}

/// Place every part of an arm whose base is `base` (world) at the configuration `frames`.
pub(crate) fn place<'a>(parts: &'a [BodyPart], base: &Pose, frames: &Frames) -> Vec<PlacedPart<'a>> {
    parts
        .iter()
        .map(|p| {
            let frame = match p.attachment {
                Attachment::Base => Pose::identity(),
                Attachment::Joint(i) => frames.joints[i],
                Attachment::Tool => frames.tip,
            };
            let world = base * frame * p.offset;
            PlacedPart {
                link: &p.link,
                pose: to_parry(&world),
                centre: world.translation.vector,
                bound: p.bound,
                shape: p.primitive.shape(),
            }
        })
        .collect()
}

/// The closest pair of parts of two arms found by [`min_distance`].
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Closest<'a> {
    /// Distance, m (0 when they overlap; infinite when either arm has no parts).
    pub distance: f64,
    /// Links (or gripper) of the two parts.
    pub links: Option<(&'a str, &'a str)>,
}

/// Smallest distance between any part of `a` and any part of `b` (0 when they overlap), m.
/// Stops as soon as it finds a pair closer than `stop_below`: callers that only need a yes/no
/// answer against a margin pass the margin, callers that want the exact value pass 0.
pub(crate) fn min_distance<'a>(a: &[PlacedPart<'a>], b: &[PlacedPart<'a>], stop_below: f64) -> Closest<'a> {
    let mut best = Closest {
        distance: f64::INFINITY,
        links: None,
    };
    for pa in a {
        for pb in b {
            // The bounding spheres give a lower bound on the pair's distance: skip the exact
            // query when even that bound cannot improve on the best so far.
            let lower = (pa.centre - pb.centre).norm() - pa.bound - pb.bound;
            if lower >= best.distance {
                continue;
            }
            let d = match parry3d::query::distance(&pa.pose, pa.shape, &pb.pose, pb.shape) {
                Ok(d) => f64::from(d.distance),
                // Every primitive pair used here is supported; should one not be, fall back to
                // the conservative bound so the check never passes by accident.
                Err(_) => lower.max(0.0),
            };
            if d < best.distance {
                best = Closest {
                    distance: d,
                    links: Some((pa.link, pb.link)),
                };
                if d < stop_below {
                    return best;
                }
            }
        }
    }
    best
}

/// Height of a placed part's lowest point, world z, m: the support point along -z (exact for
/// the convex primitives used here).
pub(crate) fn lowest_z(part: &PlacedPart<'_>) -> f64 {
    match part.shape.as_support_map() {
        Some(s) => f64::from(s.support_point(&part.pose, ParryVector::NEG_Z).z),
        None => f64::from(part.shape.compute_aabb(&part.pose).mins.z),
    }
}

/// Whether two placed parts overlap (touching counts as clear).
pub(crate) fn overlap(a: &PlacedPart<'_>, b: &PlacedPart<'_>) -> bool {
    if (a.centre - b.centre).norm() >= a.bound + b.bound {
        return false;
    }
    match parry3d::query::distance(&a.pose, a.shape, &b.pose, b.shape) {
        Ok(d) => d.distance <= 0.0,
        // Unsupported pair (none is, with these primitives): the bounding spheres overlap, so
        // count it as a collision rather than pass it unchecked.
        Err(_) => true,
    }
}

impl PlacedPart<'_> {
    /// The link (or gripper) the part belongs to.
    pub(crate) fn link(&self) -> &str {
        self.link
    }
}

/// nalgebra pose (f64) to parry's glam pose (f32).
pub(crate) fn to_parry(p: &Pose) -> ParryPose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    ParryPose::from_parts(
        ParryVector::new(t.x as f32, t.y as f32, t.z as f32),
        ParryRotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

/// The rotation that turns parry's y-axis shapes (cylinder, capsule) into URDF's z-axis ones.
pub(crate) fn y_to_z() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::pose_from_xyz_rpy;
    use crate::reach::kinematics::MAX_DOF;

    fn frames_at_identity() -> Frames {
        Frames {
            joints: [Pose::identity(); MAX_DOF],
            tip: Pose::identity(),
        }
    }

    fn cylinder_part(offset: Pose) -> BodyPart {
        // A URDF cylinder along z: radius 0.05, length 0.4.
        BodyPart::new(
            "rod".into(),
            Attachment::Base,
            Pose::from_parts(offset.translation, offset.rotation * y_to_z()),
            Primitive::Cylinder(Cylinder::new(0.2, 0.05)),
        )
    }

    #[test]
    fn distance_between_parallel_rods_is_the_gap() {
        let a = [cylinder_part(Pose::identity())];
        let b = [cylinder_part(pose_from_xyz_rpy([0.3, 0.0, 0.0], [0.0; 3]))];
        let f = frames_at_identity();
        let d = min_distance(
            &place(&a, &Pose::identity(), &f),
            &place(&b, &Pose::identity(), &f),
            0.0,
        )
        .distance;
        assert!((d - 0.2).abs() < 1e-5, "{d}");
    }

    #[test]
    fn the_urdf_axis_is_z() {
        // Two z-rods stacked end to end along z with a 0.1 gap: only right if the cylinder's
        // axis really is z after the y_to_z turn.
        let a = [cylinder_part(Pose::identity())];
        let b = [cylinder_part(pose_from_xyz_rpy([0.0, 0.0, 0.5], [0.0; 3]))];
        let f = frames_at_identity();
        let d = min_distance(
            &place(&a, &Pose::identity(), &f),
            &place(&b, &Pose::identity(), &f),
            0.0,
        )
        .distance;
        assert!((d - 0.1).abs() < 1e-5, "{d}");
    }

    #[test]
    fn overlapping_parts_are_at_zero() {
        let a = [cylinder_part(Pose::identity())];
        let b = [cylinder_part(pose_from_xyz_rpy(
            [0.05, 0.0, 0.0],
            [0.0, 1.0, 0.0],
        ))];
        let f = frames_at_identity();
        let d = min_distance(
            &place(&a, &Pose::identity(), &f),
            &place(&b, &Pose::identity(), &f),
            0.0,
        )
        .distance;
        assert_eq!(d, 0.0);
    }
}
