//! A serial chain of revolute joints in plain nalgebra 0.33, and its damped least-squares IK.
//!
//! The chain is extracted once from the `k` chain the URDF loads into (see `arm.rs`). The hot
//! path (IK for every candidate pair) then runs on fixed-size matrices with no allocation and no
//! locking: k keeps its joint state behind a mutex per node and builds dynamic matrices each
//! step; its `JacobianIkSolver` (100 iterations, up to 20 starts) measured about 170 us per
//! xArm7 pose against about 20 us here (benches/reach.rs), and the reach stage runs hundreds of
//! IK solves per plan.

use nalgebra::{Matrix6, SMatrix, Unit, UnitQuaternion, Vector3, Vector6};
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::geometry::{so3_log, Pose};

/// Most joints a chain may have: fixed-size buffers keep IK free of allocation.
pub(crate) const MAX_DOF: usize = 8;

/// One revolute joint: its frame at zero is `origin` in the previous joint's frame (or the arm
/// base for the first joint), and it turns about `axis` of that frame.
#[derive(Debug, Clone)]
pub(crate) struct RevoluteJoint {
    pub name: String,
    pub origin: Pose,
    pub axis: Unit<Vector3<f64>>,
    pub lower: f64,
    pub upper: f64,
}

/// The joints from the arm base to the flange, and the fixed transform from the last joint's
/// frame to the tool point IK drives (flange plus TCP offset).
#[derive(Debug, Clone)]
pub(crate) struct JointChain {
    pub joints: Vec<RevoluteJoint>,
    /// Last joint frame -> tool point.
    pub tip: Pose,
}

/// How the solver searches; the defaults were tuned on the two arms of the cell
/// (tests/reach.rs checks the success rate, benches/reach.rs the time).
#[derive(Debug, Clone, Copy)]
pub(crate) struct IkParams {
    /// Iterations per start.
    pub max_iterations: usize,
    /// Random starts tried after the given seeds.
    pub random_restarts: usize,
    /// Converged when the tool point is this close, m.
    pub position_tolerance: f64,
    /// ... and the orientation this close, rad.
    pub angle_tolerance: f64,
    /// Metres per radian when position and rotation errors share one least-squares cost:
    /// about a forearm's length, so a degree of wrist error weighs like a few millimetres.
    pub rotation_weight: f64,
    /// Largest joint move per iteration, rad: keeps the linearisation honest far from the goal.
    pub max_step: f64,
}

impl Default for IkParams {
    fn default() -> Self {
        IkParams {
            max_iterations: 30,
            random_restarts: 16,
            position_tolerance: 2e-5,
            angle_tolerance: 2e-4,
            rotation_weight: 0.3,
            max_step: 0.6,
        }
    }
}

/// Added to the numerically found reach: the coordinate ascent stops within micrometres of a
/// local maximum, and a centimetre more keeps a wrong reject impossible in practice while still
/// rejecting targets a few centimetres out.
const REACH_ALLOWANCE: f64 = 0.01;

/// A necessary condition for reaching a tool pose (see [`JointChain::reach_bound`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct ReachBound {
    /// The first joint's origin, base frame.
    shoulder: Vector3<f64>,
    /// Centre of the circle (a point when `radius` is 0) the inner joint's origin lies on, in
    /// the last joint's frame.
    centre: Vector3<f64>,
    radius: f64,
    /// Farthest the inner joint's origin gets from the shoulder.
    reach: f64,
}

impl ReachBound {
    /// Whether a last-joint frame at `last_joint` (base frame) might be reachable.
    pub fn admits(&self, last_joint: &Pose) -> bool {
        let c = last_joint * nalgebra::Point3::from(self.centre);
        (c.coords - self.shoulder).norm() <= self.reach + self.radius
    }
}

/// Joint positions in a fixed buffer; only the first `dof` entries are used.
pub(crate) type JointBuf = [f64; MAX_DOF];

/// The world frames of each joint (after its rotation) and the tool point, at one configuration.
pub(crate) struct Frames {
    pub joints: [Pose; MAX_DOF],
    pub tip: Pose,
}

impl JointChain {
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Frames of every joint and the tool point, in the arm base frame.
    pub fn frames(&self, q: &[f64]) -> Frames {
        let mut joints = [Pose::identity(); MAX_DOF];
        let mut t = Pose::identity();
        for (i, (j, qi)) in self.joints.iter().zip(q).enumerate() {
            t = t * j.origin * UnitQuaternion::from_axis_angle(&j.axis, *qi);
            joints[i] = t;
        }
        Frames {
            joints,
            tip: t * self.tip,
        }
    }

    /// The tool point in the arm base frame.
    pub fn tip_pose(&self, q: &[f64]) -> Pose {
        self.frames(q).tip
    }

    /// Normalised distance to the nearest joint limit: 1 at mid-range, 0 at a limit.
    pub fn limit_margin(&self, q: &[f64]) -> f64 {
        self.joints
            .iter()
            .zip(q)
            .map(|(j, qi)| {
                let half = 0.5 * (j.upper - j.lower);
                ((qi - j.lower).min(j.upper - qi) / half).clamp(0.0, 1.0)
            })
            .fold(1.0, f64::min)
    }

    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dof()
            && self
                .joints
                .iter()
                .zip(q)
                .all(|(j, qi)| *qi >= j.lower - 1e-12 && *qi <= j.upper + 1e-12)
    }

    fn clamp(&self, q: &mut JointBuf) {
        for (j, qi) in self.joints.iter().zip(q.iter_mut()) {
            *qi = qi.clamp(j.lower, j.upper);
        }
    }

    /// Shift joints whose range spans more than a turn by whole turns towards mid-range: the
    /// same pose, further from the limits (and less cable wind-up on the real arm).
    fn wrap_towards_middle(&self, q: &mut JointBuf) {
        use std::f64::consts::TAU;
        for (j, qi) in self.joints.iter().zip(q.iter_mut()) {
            let mid = 0.5 * (j.lower + j.upper);
            while *qi - mid > 0.5 * TAU && *qi - TAU >= j.lower {
                *qi -= TAU;
            }
            while mid - *qi > 0.5 * TAU && *qi + TAU <= j.upper {
                *qi += TAU;
            }
        }
    }

    /// A random configuration within the limits; joints that turn more than a full circle are
    /// drawn from one turn about mid-range, since the rest repeats the same poses.
    fn random_configuration(&self, rng: &mut ChaCha8Rng) -> JointBuf {
        use std::f64::consts::PI;
        let mut q = [0.0; MAX_DOF];
        for (j, qi) in self.joints.iter().zip(q.iter_mut()) {
            let mid = 0.5 * (j.lower + j.upper);
            let lo = j.lower.max(mid - PI);
            let hi = j.upper.min(mid + PI);
            *qi = rng.random_range(lo..=hi);
        }
        q
    }

    /// Weighted pose error `(p* - p, w log(R* R^T))` of the tool point, in the base frame.
    fn error(&self, tip: &Pose, target: &Pose, w: f64) -> Vector6<f64> {
        let dp = target.translation.vector - tip.translation.vector;
        let dr = so3_log(&(target.rotation * tip.rotation.inverse()));
        Vector6::new(dp.x, dp.y, dp.z, w * dr.x, w * dr.y, w * dr.z)
    }

    /// The geometric Jacobian of the tool point in the base frame, rotation rows weighted;
    /// columns past `dof` are zero.
    fn jacobian(&self, frames: &Frames, w: f64) -> SMatrix<f64, 6, MAX_DOF> {
        let mut jac = SMatrix::<f64, 6, MAX_DOF>::zeros();
        let p = frames.tip.translation.vector;
        for (i, joint) in self.joints.iter().enumerate() {
            let f = &frames.joints[i];
            let z = f.rotation * joint.axis.into_inner();
            let v = z.cross(&(p - f.translation.vector));
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&(z * w));
        }
        jac
    }

    /// Levenberg-Marquardt from one start. Returns the converged configuration, or `None` when
    /// the start stalls or runs out of iterations.
    fn solve_from(&self, target: &Pose, start: &JointBuf, s: &IkParams) -> Option<JointBuf> {
        let w = s.rotation_weight;
        let converged = |e: &Vector6<f64>| {
            e.fixed_rows::<3>(0).norm() < s.position_tolerance
                && e.fixed_rows::<3>(3).norm() < s.angle_tolerance * w
        };
        let mut q = *start;
        self.clamp(&mut q);
        let mut frames = self.frames(&q[..self.dof()]);
        let mut e = self.error(&frames.tip, target, w);
        let mut cost = e.norm_squared();
        // Damping starts small (Gauss-Newton near a solution) and grows when a step fails,
        // which turns the step towards gradient descent; a start whose damping explodes sits in
        // a local minimum or against a limit and is abandoned for the next start.
        let mut damping = 1e-4;
        for _ in 0..s.max_iterations {
            if converged(&e) {
                return Some(q);
            }
            let jac = self.jacobian(&frames, w);
            let a = jac * jac.transpose() + Matrix6::identity() * damping;
            let y = a.cholesky()?.solve(&e);
            let mut dq = jac.transpose() * y;
            let largest = dq.amax();
            if largest > s.max_step {
                dq *= s.max_step / largest;
            }
            let mut trial = q;
            for (t, d) in trial.iter_mut().zip(dq.iter()).take(self.dof()) {
                *t += d;
            }
            self.clamp(&mut trial);
            let trial_frames = self.frames(&trial[..self.dof()]);
            let trial_e = self.error(&trial_frames.tip, target, w);
            let trial_cost = trial_e.norm_squared();
            if trial_cost < cost {
                q = trial;
                frames = trial_frames;
                e = trial_e;
                cost = trial_cost;
                damping = (damping * 0.3).max(1e-9);
            } else {
                damping *= 10.0;
                if damping > 1e3 {
                    return None;
                }
            }
        }
        converged(&e).then_some(q)
    }

    /// Solve for the tool point at `target` (base frame): each seed first, then random starts
    /// from a generator seeded by `rng_seed`, so a call is reproducible. Seeds of the wrong
    /// length are skipped. With `wrap`, joints that turn more than a full circle are moved by
    /// whole turns towards mid-range; without, the answer stays next to the seed it came from.
    pub fn solve<'a>(
        &self,
        target: &Pose,
        seeds: impl IntoIterator<Item = &'a [f64]>,
        s: &IkParams,
        rng_seed: u64,
        wrap: bool,
    ) -> Option<Vec<f64>> {
        let n = self.dof();
        let finish = |mut q: JointBuf| {
            if wrap {
                self.wrap_towards_middle(&mut q);
            }
            q[..n].to_vec()
        };
        for seed in seeds {
            if seed.len() != n {
                continue;
            }
            let mut start = [0.0; MAX_DOF];
            start[..n].copy_from_slice(seed);
            if let Some(q) = self.solve_from(target, &start, s) {
                return Some(finish(q));
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(rng_seed);
        for _ in 0..s.random_restarts {
            let start = self.random_configuration(&mut rng);
            if let Some(q) = self.solve_from(target, &start, s) {
                return Some(finish(q));
            }
        }
        None
    }

    /// A bound on where the tool point can be, for rejecting targets before any IK.
    ///
    /// The target fixes the last joint's frame. Walking back from it, the previous joint's
    /// origin is either fixed too (its offset lies along the last axis, as on a spherical-ish
    /// wrist) or on a circle about the last axis; further zero offsets keep the same point. The
    /// largest distance of that point from the shoulder (the first joint's origin) is found
    /// numerically: random configurations, then coordinate ascent from the best few, plus a
    /// small allowance; the triangle inequality over the link offsets caps it from above, so
    /// the bound is never below that rigorous one by more than the allowance's shortfall.
    pub fn reach_bound(&self) -> ReachBound {
        let n = self.dof();
        let shoulder = self.joints[0].origin.translation.vector;
        let last = &self.joints[n - 1];
        // Origin of the previous frame seen from the last joint's frame, at q_last = 0.
        let s = -(last.origin.rotation.inverse() * last.origin.translation.vector);
        let along = last.axis.dot(&s);
        let perpendicular = (s - last.axis.into_inner() * along).norm();
        let centre = last.axis.into_inner() * along;
        if n < 2 {
            let reach = self.tip.translation.vector.norm();
            return ReachBound {
                shoulder,
                centre: Vector3::zeros(),
                radius: 0.0,
                reach,
            };
        }
        let mut inner = n - 2;
        while inner > 0 && self.joints[inner].origin.translation.vector.norm() < 1e-12 {
            inner -= 1;
        }
        let rigorous: f64 = self.joints[1..=inner]
            .iter()
            .map(|j| j.origin.translation.vector.norm())
            .sum();
        let distance = |q: &[f64]| (self.frames(q).joints[inner].translation.vector - shoulder).norm();
        let mut rng = ChaCha8Rng::seed_from_u64(0x7eac);
        let mut samples: Vec<(f64, JointBuf)> = (0..2000)
            .map(|_| {
                let q = self.random_configuration(&mut rng);
                (distance(&q[..n]), q)
            })
            .collect();
        samples.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut best = 0.0f64;
        for (mut d, mut q) in samples.into_iter().take(8) {
            let mut step = 0.5;
            while step > 1e-5 {
                let mut improved = false;
                for j in 0..=inner {
                    for sign in [-1.0, 1.0] {
                        let mut trial = q;
                        trial[j] = (q[j] + sign * step).clamp(self.joints[j].lower, self.joints[j].upper);
                        let dt = distance(&trial[..n]);
                        if dt > d {
                            d = dt;
                            q = trial;
                            improved = true;
                        }
                    }
                }
                if !improved {
                    step *= 0.5;
                }
            }
            best = best.max(d);
        }
        ReachBound {
            shoulder,
            centre,
            radius: perpendicular,
            reach: rigorous.min(best + REACH_ALLOWANCE),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// A planar-ish three-joint chain plus a wrist: enough to test frames and the solver
    /// without a URDF.
    fn test_chain() -> JointChain {
        let j = |name: &str, xyz: [f64; 3], rpy: [f64; 3]| RevoluteJoint {
            name: name.into(),
            origin: crate::geometry::pose_from_xyz_rpy(xyz, rpy),
            axis: Vector3::z_axis(),
            lower: -3.0,
            upper: 3.0,
        };
        JointChain {
            joints: vec![
                j("a", [0.0, 0.0, 0.2], [0.0, 0.0, 0.0]),
                j("b", [0.0, 0.0, 0.0], [-FRAC_PI_2, 0.0, 0.0]),
                j("c", [0.0, -0.3, 0.0], [0.0, 0.0, 0.0]),
                j("d", [0.0, -0.25, 0.0], [FRAC_PI_2, 0.0, 0.0]),
                j("e", [0.0, 0.0, 0.0], [-FRAC_PI_2, 0.0, 0.0]),
                j("f", [0.0, -0.08, 0.0], [FRAC_PI_2, 0.0, 0.0]),
            ],
            tip: Pose::translation(0.0, 0.0, 0.1),
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let c = test_chain();
        let q = [0.3, -0.4, 0.9, 0.2, -0.7, 1.1];
        let jac = c.jacobian(&c.frames(&q), 1.0);
        let h = 1e-6;
        for i in 0..6 {
            let mut qp = q;
            qp[i] += h;
            let a = c.tip_pose(&q);
            let b = c.tip_pose(&qp);
            let dp = (b.translation.vector - a.translation.vector) / h;
            let dr = so3_log(&(b.rotation * a.rotation.inverse())) / h;
            let col = jac.column(i);
            assert!((col.fixed_rows::<3>(0) - dp).norm() < 1e-5, "joint {i} linear");
            assert!((col.fixed_rows::<3>(3) - dr).norm() < 1e-5, "joint {i} angular");
        }
    }

    #[test]
    fn solver_recovers_a_pose_from_a_far_seed() {
        let c = test_chain();
        let q_true = [0.5, -0.6, 1.0, 0.4, 0.8, -1.2];
        let target = c.tip_pose(&q_true);
        let s = IkParams::default();
        let q = c.solve(&target, [&[0.0; 6][..]], &s, 7, true).expect("reachable");
        let got = c.tip_pose(&q);
        assert!((got.translation.vector - target.translation.vector).norm() < 1e-4);
        assert!(got.rotation.angle_to(&target.rotation) < 1e-3);
        assert!(c.within_limits(&q));
    }

    #[test]
    fn limit_margin_is_one_at_mid_range_and_zero_at_a_limit() {
        let c = test_chain();
        assert!((c.limit_margin(&[0.0; 6]) - 1.0).abs() < 1e-12);
        assert!(c.limit_margin(&[3.0, 0.0, 0.0, 0.0, 0.0, 0.0]).abs() < 1e-12);
        assert!((c.limit_margin(&[1.5, 0.0, 0.0, 0.0, 0.0, 0.0]) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn wrapping_keeps_the_pose_and_moves_towards_mid_range() {
        let mut c = test_chain();
        c.joints[0].lower = -2.0 * std::f64::consts::TAU;
        c.joints[0].upper = 2.0 * std::f64::consts::TAU;
        let mut q = [0.0; MAX_DOF];
        q[0] = 5.5;
        let before = c.tip_pose(&q[..6]);
        c.wrap_towards_middle(&mut q);
        assert!((q[0] - (5.5 - std::f64::consts::TAU)).abs() < 1e-12);
        let after = c.tip_pose(&q[..6]);
        assert!((after.translation.vector - before.translation.vector).norm() < 1e-12);
    }
}
