//! Poses and the (t, log R) chart the planner and the diffusion model share.
//!
//! A gripper pose is an `Isometry3<f64>` (TCP in some frame). The diffusion chart is not the SE(3)
//! logarithm: per gripper it is `v = (t, log R)` in R^6, and a pair stacks two of them in R^12
//! (first gripper, then second). Updates are left perturbations: `R <- Exp(dw) R`, `t <- t + dt`,
//! so a gradient returned in the chart moves translation and rotation independently.

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
#[cfg(test)]
use nalgebra::{SVector, Unit, Vector6};
use serde::{Deserialize, Serialize};

/// A pose in the configuration: translation in metres and roll-pitch-yaw in radians
/// (URDF convention: about fixed X, then Y, then Z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct XyzRpy {
    /// Translation, m.
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw, radians. Default zero.
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl XyzRpy {
    /// The pose as a `parent <- child` transform.
    pub fn to_pose(&self) -> Pose {
        pose_from_xyz_rpy(self.xyz, self.rpy)
    }
}

/// Axis-aligned box in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Aabb {
    /// The corner with the smallest x, y and z, m.
    pub min: [f64; 3],
    /// The corner with the largest x, y and z, m.
    pub max: [f64; 3],
}

impl Aabb {
    /// The `min` corner as a point.
    pub fn min_point(&self) -> Point3<f64> {
        Point3::from(self.min)
    }
    /// The `max` corner as a point.
    pub fn max_point(&self) -> Point3<f64> {
        Point3::from(self.max)
    }
    /// Whether `p` lies in the box, its faces included.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}

/// A rigid transform `parent <- child` in metres.
pub type Pose = Isometry3<f64>;
/// Below this rotation angle the series expansions of Exp and Log are used, which keeps them
/// accurate to machine precision where `sin(theta)/theta` would lose digits.
const SMALL_ANGLE: f64 = 1e-6;

/// Exp: rotation vector (axis times angle, radians) to a unit quaternion.
pub fn so3_exp(w: &Vector3<f64>) -> UnitQuaternion<f64> {
    let theta = w.norm();
    let half = 0.5 * theta;
    // sin(theta/2)/theta, by series near zero.
    let k = if theta < SMALL_ANGLE {
        0.5 - theta * theta / 48.0
    } else {
        half.sin() / theta
    };
    UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(half.cos(), k * w.x, k * w.y, k * w.z))
}

/// Log: unit quaternion to its rotation vector, angle in [0, pi].
///
/// Works through the quaternion with `atan2`, which stays well conditioned at both ends: tiny
/// angles and angles near pi (where the rotation-matrix trace formula loses the axis).
pub fn so3_log(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let q = q.quaternion();
    // q and -q are the same rotation: pick w >= 0 so the angle is in [0, pi].
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let s = v.norm();
    if s < SMALL_ANGLE {
        // theta ~ 2 s / w; the first-order term is exact enough here.
        return v * (2.0 / w);
    }
    let theta = 2.0 * s.atan2(w);
    v * (theta / s)
}

/// The TCP pose whose z axis is `approach` and whose y axis is `closing` (made orthogonal to
/// `approach`), at `position`. Returns `None` when the two axes are (nearly) parallel.
pub fn tcp_pose(position: Point3<f64>, approach: &Vector3<f64>, closing: &Vector3<f64>) -> Option<Pose> {
    let z = approach.try_normalize(1e-12)?;
    let y = (closing - z * z.dot(closing)).try_normalize(1e-9)?;
    let x = y.cross(&z);
    let rot = Rotation3::from_basis_unchecked(&[x, y, z]);
    Some(Isometry3::from_parts(
        position.into(),
        UnitQuaternion::from_rotation_matrix(&rot),
    ))
}

/// Pose from a translation and a quaternion given as `[qx, qy, qz, qw]` (the ROS order).
/// The quaternion is normalised; `None` if it is (nearly) zero.
pub fn pose_from_xyz_quat(t: [f64; 3], q: [f64; 4]) -> Option<Pose> {
    let quat = nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]);
    let n = quat.norm();
    if !n.is_finite() || n <= 1e-9 {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(quat),
    ))
}

/// Pose from a translation and roll-pitch-yaw (URDF convention: fixed axes X, then Y, then Z).
pub fn pose_from_xyz_rpy(t: [f64; 3], rpy: [f64; 3]) -> Pose {
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// A pose's quaternion in the ROS order `[qx, qy, qz, qw]`, with `qw >= 0`.
pub fn quat_xyzw(pose: &Pose) -> [f64; 4] {
    let q = pose.rotation.quaternion();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.i, s * q.j, s * q.k, s * q.w]
}

// The chart's conversions: the sampler works in the chart in f32 (`sampling::diffusion`), so
// these serve the tests that pin its conventions down.
/// One gripper in the chart: translation then rotation vector.
#[cfg(test)]
type GraspVector = Vector6<f64>;
/// A grasp pair in the chart: first gripper's six, then the second's.
#[cfg(test)]
type PairVector = SVector<f64, 12>;

/// A pose's chart coordinates `(t, log R)`.
#[cfg(test)]
fn pose_to_chart(pose: &Pose) -> GraspVector {
    let t = pose.translation.vector;
    let w = so3_log(&pose.rotation);
    Vector6::new(t.x, t.y, t.z, w.x, w.y, w.z)
}

/// The pose at chart coordinates `(t, log R)`.
#[cfg(test)]
fn chart_to_pose(v: &GraspVector) -> Pose {
    Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        so3_exp(&Vector3::new(v[3], v[4], v[5])),
    )
}

/// A pair's chart coordinates, first gripper then second.
#[cfg(test)]
fn pair_to_chart(first: &Pose, second: &Pose) -> PairVector {
    let mut v = PairVector::zeros();
    v.fixed_rows_mut::<6>(0).copy_from(&pose_to_chart(first));
    v.fixed_rows_mut::<6>(6).copy_from(&pose_to_chart(second));
    v
}

/// The pair at chart coordinates `v`.
#[cfg(test)]
fn chart_to_pair(v: &PairVector) -> (Pose, Pose) {
    (
        chart_to_pose(&v.fixed_rows::<6>(0).into_owned()),
        chart_to_pose(&v.fixed_rows::<6>(6).into_owned()),
    )
}

/// Left perturbation of one gripper: `R <- Exp(dw) R`, `t <- t + dt`, with `d = (dt, dw)`.
#[cfg(test)]
fn left_perturb(pose: &Pose, d: &GraspVector) -> Pose {
    let dt = Vector3::new(d[0], d[1], d[2]);
    let dw = Vector3::new(d[3], d[4], d[5]);
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + dt),
        so3_exp(&dw) * pose.rotation,
    )
}

/// The TCP frame's axes in the parent frame: [x, closing y, approach z].
#[cfg(test)]
fn tcp_axes(pose: &Pose) -> [Unit<Vector3<f64>>; 3] {
    let r = pose.rotation;
    [
        Unit::new_unchecked(r * Vector3::x()),
        Unit::new_unchecked(r * Vector3::y()),
        Unit::new_unchecked(r * Vector3::z()),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    fn rot_close(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>, tol: f64) -> bool {
        a.angle_to(b) < tol
    }

    proptest! {
        #[test]
        fn exp_log_round_trip(axis in prop::array::uniform3(-1.0f64..1.0), angle in 0.0f64..(PI - 1e-9)) {
            let a = Vector3::from(axis);
            prop_assume!(a.norm() > 1e-3);
            let w = a.normalize() * angle;
            let back = so3_log(&so3_exp(&w));
            prop_assert!((back - w).norm() < 1e-9, "w {w:?} back {back:?}");
        }

        #[test]
        fn log_exp_round_trip_any_rotation(r in prop::array::uniform3(-PI..PI)) {
            let q = UnitQuaternion::from_euler_angles(r[0], r[1], r[2]);
            let w = so3_log(&q);
            prop_assert!(w.norm() <= PI + 1e-12);
            prop_assert!(rot_close(&so3_exp(&w), &q, 1e-9));
        }

        #[test]
        fn chart_round_trip(t in prop::array::uniform3(-2.0f64..2.0), r in prop::array::uniform3(-PI..PI)) {
            let p = pose_from_xyz_rpy(t, r);
            let back = chart_to_pose(&pose_to_chart(&p));
            prop_assert!((back.translation.vector - p.translation.vector).norm() < 1e-12);
            prop_assert!(rot_close(&back.rotation, &p.rotation, 1e-9));
        }

        #[test]
        fn pair_chart_round_trip(a in prop::array::uniform3(-PI..PI), b in prop::array::uniform3(-PI..PI)) {
            let p1 = pose_from_xyz_rpy([0.1, 0.2, 0.3], a);
            let p2 = pose_from_xyz_rpy([-0.4, 0.0, 0.9], b);
            let (q1, q2) = chart_to_pair(&pair_to_chart(&p1, &p2));
            prop_assert!(rot_close(&q1.rotation, &p1.rotation, 1e-9));
            prop_assert!(rot_close(&q2.rotation, &p2.rotation, 1e-9));
            prop_assert!((q2.translation.vector - p2.translation.vector).norm() < 1e-12);
        }

        #[test]
        fn left_perturbation_composes_on_the_left(r in prop::array::uniform3(-PI..PI), d in prop::array::uniform3(-0.5f64..0.5)) {
            let p = pose_from_xyz_rpy([0.3, -0.1, 0.2], r);
            let dv = Vector6::new(0.01, -0.02, 0.03, d[0], d[1], d[2]);
            let q = left_perturb(&p, &dv);
            let expected = so3_exp(&Vector3::new(d[0], d[1], d[2])) * p.rotation;
            prop_assert!(rot_close(&q.rotation, &expected, 1e-12));
            prop_assert!((q.translation.vector - p.translation.vector - Vector3::new(0.01, -0.02, 0.03)).norm() < 1e-12);
        }
    }

    #[test]
    fn rotations_near_pi_keep_their_axis() {
        for eps in [0.0, 1e-12, 1e-9, 1e-6, 1e-3] {
            let axis = Vector3::new(1.0, 2.0, -0.5).normalize();
            let w = axis * (PI - eps);
            let back = so3_log(&so3_exp(&w));
            // At exactly pi the axis sign is ambiguous: both are the same rotation.
            let same = (back - w).norm() < 1e-8 || (eps == 0.0 && (back + w).norm() < 1e-8);
            assert!(same, "eps {eps}: {back:?} vs {w:?}");
            assert!(rot_close(&so3_exp(&back), &so3_exp(&w), 1e-9));
        }
    }

    #[test]
    fn tiny_angles_are_exact() {
        for theta in [0.0, 1e-15, 1e-10, 1e-7, 1e-5] {
            let w = Vector3::new(0.3, -0.4, 0.5).normalize() * theta;
            let q = so3_exp(&w);
            assert!((q.norm() - 1.0).abs() < 1e-15);
            let back = so3_log(&q);
            assert!(
                (back - w).norm() <= 1e-15 + 1e-12 * theta,
                "theta {theta}: {back:?}"
            );
        }
    }

    #[test]
    fn exp_matches_nalgebra() {
        let w = Vector3::new(0.7, -1.1, 2.0);
        let ours = so3_exp(&w);
        let theirs = UnitQuaternion::from_scaled_axis(w);
        assert!(rot_close(&ours, &theirs, 1e-12));
    }

    #[test]
    fn tcp_pose_builds_the_convention() {
        let p = tcp_pose(
            Point3::new(1.0, 2.0, 3.0),
            &Vector3::new(0.0, 0.0, -2.0),
            &Vector3::new(1.0, 0.0, 0.3),
        )
        .unwrap();
        let [x, y, z] = tcp_axes(&p);
        assert!((z.into_inner() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        assert!((y.into_inner() - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        assert!((x.cross(&y) - z.into_inner()).norm() < 1e-12);
        assert!(tcp_pose(Point3::origin(), &Vector3::z(), &Vector3::z()).is_none());
    }

    #[test]
    fn quaternion_order_is_ros() {
        let p = pose_from_xyz_quat([0.0; 3], [0.0, 0.0, 1.0, 1.0]).unwrap();
        let q = quat_xyzw(&p);
        assert!((q[2] - 0.5f64.sqrt()).abs() < 1e-12 && (q[3] - 0.5f64.sqrt()).abs() < 1e-12);
        assert!(pose_from_xyz_quat([0.0; 3], [0.0; 4]).is_none());
    }
}
