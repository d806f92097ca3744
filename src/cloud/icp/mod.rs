//! Point-to-plane ICP with a robust kernel, and the gates that decide whether its answer is
//! trusted.
//!
//! Each iteration matches every moving (source) point to its nearest target point within the
//! current correspondence distance (k-d tree), and takes one Gauss-Newton step on the weighted
//! point-to-plane residuals `n . (T p - q)` (IRLS: Tukey or Huber weights whose width is the
//! correspondence distance). The distance starts wide enough for the expected calibration error
//! and halves each time the steps become small, down to its final value; the fit has converged
//! when a step at the final distance is below the convergence thresholds.
//!
//! Target normals come from PCA of each target point's neighbours, computed only for the target
//! points that some source point matched (typically a small share of the target), turned to
//! face the target camera when its position is given; points of a known model (the table's
//! edge faces) bring their own. A Tikhonov prior (the extrinsics are
//! nearly right) keeps directions the overlap barely constrains from sliding.
//!
//! The result is gated: enough of the source must overlap the target, the inlier residuals must
//! be small, the correction must be no larger than a calibration could plausibly be off by, and
//! the fit must constrain all six degrees of freedom (a flat overlap cannot tell a slide along
//! itself). A rejected result still reports what ICP found, so the caller can log it.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::geometry::Pose;

mod gates;
mod iterations;
mod normals;

use iterations::refine;

/// Robust kernel that weights ICP residuals, so that wrong correspondences (parts one camera
/// sees and the other does not) pull less than right ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RobustKernel {
    /// Tukey's biweight: weight `(1 - (r/c)^2)^2` inside `c`, zero outside (rejects outliers).
    Tukey,
    /// Huber: weight 1 inside `c`, `c/|r|` outside (bounds their pull, never rejects).
    Huber,
}

/// Point-to-plane ICP that refines one camera's extrinsics against another's (`cloud::icp`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IcpParams {
    /// Most Gauss-Newton iterations.
    pub max_iterations: usize,
    /// Correspondence distance of the first iteration, m: at least the largest misalignment
    /// expected (a calibration off by 1.5 cm and 1.5 deg moves points about 5 cm at 1.2 m).
    pub initial_max_distance: f64,
    /// Correspondence distance it shrinks to (halving once an iteration's step is small), m;
    /// also the distance within which a point counts towards the fitness.
    pub final_max_distance: f64,
    /// Residual weighting; its width is the current correspondence distance.
    pub kernel: RobustKernel,
    /// Converged when a step at the final distance moves less than this, m ...
    pub convergence_translation: f64,
    /// ... and rotates less than this, rad.
    pub convergence_rotation: f64,
    /// Correspondences whose normals differ by more than this are ignored (when the moving
    /// points have normals), rad.
    pub max_normal_angle: f64,
    /// Weight of the prior that the extrinsics are right, per unit of match weight: the total
    /// correction (translation, and rotation times the cloud's radius) is penalised like this
    /// share of a match per metre, so directions the overlap barely constrains stay put.
    pub prior_weight: f64,
    /// Neighbours used for each target normal (PCA; computed only for matched target points).
    pub normal_neighbours: usize,
    /// The moving cloud is thinned to one point per voxel of this edge before ICP, m.
    pub source_voxel: f64,
    /// Gate: least share of moving points with a correspondence within `final_max_distance`.
    pub min_fitness: f64,
    /// Gate: largest RMS point-to-plane residual of those inliers, m.
    pub max_rmse: f64,
    /// Gate: largest correction translation trusted, m (a 1.5 cm, 1.5 deg calibration error
    /// moves the object by up to 5 cm).
    pub max_correction_translation: f64,
    /// Gate: largest correction rotation trusted, rad.
    pub max_correction_rotation: f64,
    /// Gate: least constraint on the weakest rigid motion: the smallest eigenvalue of the
    /// inlier normal equations (rotations scaled by the inliers' RMS radius) per inlier; 1/3
    /// for normals spread over the sphere, 0 for a plane, which cannot tell a slide along it.
    pub min_constraint: f64,
    /// Gate: least drop of the fit's truncated cost (the share of camera2 points, each counted
    /// by its squared residual over the final distance, unmatched as 1) from the extrinsics as
    /// they are to the correction, per cm the correction moves camera2's points (RMS; counted
    /// up to twice the final distance, past which the truncated cost can drop no further).
    /// Where the cameras share too little surface, ICP slides on the noise of plane normals:
    /// measured 0.028 per cm at most (1.4 cm for 0.041, 3.1 cm for 0.004); fixing a real
    /// calibration error of 0.5 to 1.5 deg dropped it by 0.05-0.32 per cm.
    pub min_cost_drop: f64,
}

impl Default for IcpParams {
    fn default() -> Self {
        IcpParams {
            max_iterations: 40,
            initial_max_distance: 0.08,
            final_max_distance: 0.01,
            kernel: RobustKernel::Tukey,
            convergence_translation: 1e-4,
            convergence_rotation: 1e-4,
            max_normal_angle: std::f64::consts::FRAC_PI_6,
            prior_weight: 0.0002,
            normal_neighbours: 12,
            source_voxel: 0.01,
            min_fitness: 0.25,
            max_rmse: 0.006,
            max_correction_translation: 0.08,
            max_correction_rotation: 0.0873,
            min_constraint: 0.015,
            min_cost_drop: 0.04,
        }
    }
}

pub(crate) use normals::pca_normal;

/// Why an ICP result is not trusted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IcpRejection {
    /// No source point has a target point within the correspondence distance (or one of the
    /// clouds is empty, or the target has fewer than three points).
    #[error("no overlap: no moving point has a target point within {max_distance} m")]
    NoOverlap {
        /// The correspondence distance, m.
        max_distance: f64,
    },
    /// Too small a share of the source overlaps the target after alignment.
    #[error("fitness {fitness:.3} is below the minimum {min:.3}")]
    LowFitness {
        /// Share of source points with a target point within the final distance.
        fitness: f64,
        /// The gate.
        min: f64,
    },
    /// The inlier residuals are too large.
    #[error("inlier RMSE {rmse:.4} m is above the maximum {max:.4} m")]
    HighRmse {
        /// Inlier point-to-plane RMS residual, m.
        rmse: f64,
        /// The gate.
        max: f64,
    },
    /// The correction is larger than a calibration error could be.
    #[error(
        "correction of {translation:.4} m and {rotation_deg:.3} deg exceeds the maximum {max_translation:.4} m / {max_rotation_deg:.3} deg"
    )]
    LargeCorrection {
        /// Correction translation, m.
        translation: f64,
        /// Correction rotation, degrees.
        rotation_deg: f64,
        /// The translation gate, m.
        max_translation: f64,
        /// The rotation gate, degrees.
        max_rotation_deg: f64,
    },
    /// Some rigid motion is barely observable from the overlap (e.g. sliding along a face).
    #[error("weakest constrained direction has {constraint:.4} of the fit's constraint, below the minimum {min:.4}")]
    Degenerate {
        /// The weakest direction's share (see `IcpResult::constraint`).
        constraint: f64,
        /// The gate.
        min: f64,
    },
    /// The correction fits the overlap barely better than the extrinsics as they are: nothing
    /// in the data asks for it (the extrinsics are right, or the overlap cannot tell).
    #[error("the correction moves the points {:.1} mm but lowers the fit's cost only from {extrinsics_cost:.4} to {cost:.4}, less than the {min:.4} asked for that move: the extrinsics fit about as well", moved * 1e3)]
    NoImprovement {
        /// Cost with the extrinsics as they are.
        extrinsics_cost: f64,
        /// Cost with the correction.
        cost: f64,
        /// RMS displacement of the source points by the correction, m.
        moved: f64,
        /// The drop asked for (`min_cost_drop` per cm of `moved`, up to twice the final distance).
        min: f64,
    },
    /// The iterations ran out before the steps became small.
    #[error("did not converge in {iterations} iterations (last step {step_translation:.2e} m, {step_rotation:.2e} rad)")]
    NotConverged {
        /// Iterations run.
        iterations: usize,
        /// Translation of the last step, m.
        step_translation: f64,
        /// Rotation of the last step, rad.
        step_rotation: f64,
    },
}

impl IcpRejection {
    /// The refusal that good extrinsics end in on every frame (no correction fits better than
    /// they do): callers report it quietly, not as a warning.
    pub fn extrinsics_fit_as_well(&self) -> bool {
        matches!(self, IcpRejection::NoImprovement { .. })
    }
}

/// What ICP found and whether it is trusted.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpResult {
    /// The correction `T` that moves the source onto the target: `T * p` (target frame).
    pub correction: Pose,
    /// Share of source points with a target point within `final_max_distance` after `T`.
    pub fitness: f64,
    /// RMS point-to-plane residual of those inliers, m.
    pub rmse: f64,
    /// Inlier count behind `fitness` and `rmse`.
    pub inliers: usize,
    /// Gauss-Newton iterations run.
    pub iterations: usize,
    /// Whether the steps became small at the final distance before the iterations ran out.
    pub converged: bool,
    /// How well the weakest rigid motion is constrained: the smallest eigenvalue of the inlier
    /// normal equations (rotations scaled by the inliers' RMS radius about their centroid)
    /// over the number of inliers. 1/3 for normals spread evenly over the sphere, 0 for a plane.
    pub constraint: f64,
    /// The fit's truncated cost at `correction` (see `matches_at`): 0 for a perfect overlap, 1
    /// for none.
    pub cost: f64,
    /// The same cost with no correction, the extrinsics as they are.
    pub extrinsics_cost: f64,
    /// How far the correction moves the source points (RMS), m.
    pub moved: f64,
    /// `None` when every gate passed; otherwise the first that failed.
    pub rejection: Option<IcpRejection>,
}

impl IcpResult {
    /// True when every gate passed.
    pub fn accepted(&self) -> bool {
        self.rejection.is_none()
    }

    fn rejected(rejection: IcpRejection) -> Self {
        IcpResult {
            correction: Pose::identity(),
            fitness: 0.0,
            rmse: 0.0,
            inliers: 0,
            iterations: 0,
            converged: false,
            constraint: 0.0,
            cost: 1.0,
            extrinsics_cost: 1.0,
            moved: 0.0,
            rejection: Some(rejection),
        }
    }
}

/// Aligns `source` to `target` (both in the same frame, the source already at its initial
/// guess) by point-to-plane ICP and gates the result with `cfg`.
///
/// With `source_normals` (one per source point), a correspondence counts only when its two
/// normals are within `cfg.max_normal_angle` of each other: a table point never pulls on a
/// wall, which keeps the wide early correspondence distances from biasing the fit. With a
/// `target_viewpoint` (the target camera's centre) the target normals are turned to face it,
/// and the source normals must then face their own camera too: the comparison is signed, so
/// the two sides of a thin wall (each seen by one camera) are never matched.
pub fn icp(
    source: &[Point3<f64>],
    source_normals: Option<&[Vector3<f64>]>,
    target: &[Point3<f64>],
    target_viewpoint: Option<Point3<f64>>,
    cfg: &IcpParams,
) -> IcpResult {
    let target = IcpTarget {
        points: target,
        viewpoint: target_viewpoint,
        known_normals: None,
    };
    icp_from(source, source_normals, &target, &Pose::identity(), cfg)
}

/// What a source is aligned to: points in the source's frame, where the camera that saw them
/// stands, and the normals a model gives some of them.
#[derive(Debug, Clone, Copy)]
pub struct IcpTarget<'a> {
    /// The target points.
    pub points: &'a [Point3<f64>],
    /// The target camera's centre: estimated normals are turned to face it, and the source
    /// normals must then agree in sign too.
    pub viewpoint: Option<Point3<f64>>,
    /// Normals known in advance, one entry per point (`None` there: estimated from the point's
    /// neighbours). A known normal is used as given, never turned: a model's face points out
    /// of the solid whichever camera looks at it.
    pub known_normals: Option<&'a [Option<Vector3<f64>>]>,
}

/// [`icp`] on an [`IcpTarget`], starting from the guess `initial` (applied to the source first,
/// e.g. a table-plane alignment): the prior pulls towards `initial`, and the result's
/// `correction` and its gates are the whole correction, `initial` included.
pub fn icp_from(
    source: &[Point3<f64>],
    source_normals: Option<&[Vector3<f64>]>,
    target: &IcpTarget<'_>,
    initial: &Pose,
    cfg: &IcpParams,
) -> IcpResult {
    let moved: Vec<Point3<f64>> = source.iter().map(|p| initial * p).collect();
    let moved_normals: Option<Vec<Vector3<f64>>> =
        source_normals.map(|normals| normals.iter().map(|n| initial.rotation * n).collect());
    let mut result = refine(
        &moved,
        moved_normals.as_deref(),
        target,
        cfg,
        (source, source_normals),
        initial,
    );
    // Without overlap nothing was refined: what was found is the guess itself.
    if matches!(result.rejection, Some(IcpRejection::NoOverlap { .. })) {
        result.correction = *initial;
    }
    result
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3, SymmetricEigen};

    use super::iterations::kernel_weight;
    use super::*;
    use crate::geometry::pose_from_xyz_rpy;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Points on the outside of a sphere cap and a box corner: every motion is constrained.
    fn scene(rng: &mut ChaCha8Rng, n: usize) -> Vec<Point3<f64>> {
        let mut points = Vec::new();
        for _ in 0..n {
            let theta: f64 = rng.random_range(0.0..std::f64::consts::PI);
            let phi: f64 = rng.random_range(0.0..0.5 * std::f64::consts::PI);
            points.push(Point3::new(
                0.1 * theta.cos() * phi.sin(),
                0.1 * theta.sin() * phi.sin(),
                0.1 * phi.cos(),
            ));
            let (a, b): (f64, f64) = (rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2));
            points.push(Point3::new(a, b, -0.05));
            points.push(Point3::new(a, 0.2, b.abs()));
            points.push(Point3::new(0.2, a, b.abs()));
        }
        points
    }

    fn config() -> IcpParams {
        IcpParams::default()
    }

    #[test]
    fn recovers_a_known_misalignment() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let target = scene(&mut rng, 1500);
        let truth = pose_from_xyz_rpy([0.012, -0.008, 0.006], [0.02, -0.015, 0.025]);
        // The source is a fresh sampling of the same surfaces, moved by truth^-1.
        let source: Vec<Point3<f64>> = scene(&mut rng, 500).iter().map(|p| truth.inverse() * p).collect();
        for kernel in [RobustKernel::Tukey, RobustKernel::Huber] {
            let result = icp(&source, None, &target, None, &IcpParams { kernel, ..config() });
            assert!(result.accepted(), "{kernel:?}: {:?}", result.rejection);
            let error = result.correction * truth.inverse();
            assert!(error.translation.vector.norm() < 1e-3, "{kernel:?}: {error:?}");
            assert!(error.rotation.angle() < 1e-3, "{kernel:?}: {error:?}");
            assert!(result.fitness > 0.95 && result.rmse < 1e-3, "{result:?}");
        }
    }

    /// A box corner seen from the -x/-y side: three faces whose outward normals the source
    /// camera sees, and a target camera beyond the +x/+y side, which would turn estimated normals
    /// the other way. The known normals (a model's faces) match; estimated ones, turned to the
    /// target camera, disagree in sign with the two vertical faces, leaving only the floor.
    #[test]
    fn known_target_normals_are_used_as_given() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let faces = [-Vector3::x(), -Vector3::y(), Vector3::z()];
        let corner = |rng: &mut ChaCha8Rng, n: usize| -> Vec<(Point3<f64>, Vector3<f64>)> {
            (0..n)
                .map(|_| {
                    let (a, b): (f64, f64) = (rng.random_range(0.0..0.3), rng.random_range(0.0..0.3));
                    let face = rng.random_range(0..3);
                    let p = match face {
                        0 => Point3::new(0.0, a, b),
                        1 => Point3::new(a, 0.0, b),
                        _ => Point3::new(a, b, 0.0),
                    };
                    (p, faces[face])
                })
                .collect()
        };
        let (target, normals): (Vec<Point3<f64>>, Vec<Vector3<f64>>) =
            corner(&mut rng, 3000).into_iter().unzip();
        let known: Vec<Option<Vector3<f64>>> = normals.into_iter().map(Some).collect();
        let truth = pose_from_xyz_rpy([0.01, -0.012, 0.004], [0.01, -0.01, 0.02]);
        let (source, source_normals): (Vec<Point3<f64>>, Vec<Vector3<f64>>) = corner(&mut rng, 900)
            .into_iter()
            .map(|(p, n)| (truth.inverse() * p, truth.inverse().rotation * n))
            .unzip();
        let far_side = Some(Point3::new(1.0, 1.0, 1.0));
        let anchored = IcpTarget {
            points: &target,
            viewpoint: far_side,
            known_normals: Some(&known),
        };
        let result = icp_from(
            &source,
            Some(&source_normals),
            &anchored,
            &Pose::identity(),
            &config(),
        );
        assert!(result.accepted(), "{:?}", result.rejection);
        let error = result.correction * truth.inverse();
        assert!(error.translation.vector.norm() < 1e-3, "{error:?}");
        assert!(error.rotation.angle() < 1e-3, "{error:?}");

        let estimated = IcpTarget {
            known_normals: None,
            ..anchored
        };
        let result = icp_from(
            &source,
            Some(&source_normals),
            &estimated,
            &Pose::identity(),
            &config(),
        );
        // The floor alone fixes neither slide nor the yaw.
        assert!(
            matches!(result.rejection, Some(IcpRejection::Degenerate { .. })),
            "{result:?}"
        );
    }

    #[test]
    fn a_plane_alone_is_degenerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let plane = |rng: &mut ChaCha8Rng| -> Vec<Point3<f64>> {
            (0..3000)
                .map(|_| Point3::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3), 0.0))
                .collect()
        };
        let target = plane(&mut rng);
        let source: Vec<Point3<f64>> = plane(&mut rng)
            .iter()
            .map(|p| p + Vector3::new(0.0, 0.0, 0.004))
            .collect();
        let result = icp(&source, None, &target, None, &config());
        assert!(
            matches!(result.rejection, Some(IcpRejection::Degenerate { .. })),
            "{result:?}"
        );
    }

    #[test]
    fn disjoint_clouds_are_rejected_for_no_overlap() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let target = scene(&mut rng, 200);
        let source: Vec<Point3<f64>> = target.iter().map(|p| p + Vector3::new(1.0, 0.0, 0.0)).collect();
        let result = icp(&source, None, &target, None, &config());
        assert!(
            matches!(result.rejection, Some(IcpRejection::NoOverlap { .. })),
            "{result:?}"
        );
        assert!(matches!(
            icp(&[], None, &target, None, &config()).rejection,
            Some(IcpRejection::NoOverlap { .. })
        ));
    }

    #[test]
    fn a_correction_beyond_the_gate_is_reported_not_trusted() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let target = scene(&mut rng, 1500);
        let truth = pose_from_xyz_rpy([0.03, 0.0, 0.0], [0.0, 0.0, 0.0]);
        let source: Vec<Point3<f64>> = scene(&mut rng, 500).iter().map(|p| truth.inverse() * p).collect();
        let cfg = IcpParams {
            max_correction_translation: 0.02,
            ..config()
        };
        let result = icp(&source, None, &target, None, &cfg);
        assert!(
            matches!(result.rejection, Some(IcpRejection::LargeCorrection { .. })),
            "{result:?}"
        );
        // What ICP found is still reported.
        assert!((result.correction.translation.vector - truth.translation.vector).norm() < 1e-3);
    }

    #[test]
    fn closed_form_plane_normals_match_the_eigensolver() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for trial in 0..500 {
            // Noisy patches of random orientation and flatness.
            let normal = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize();
            let u = normal.cross(&Vector3::new(0.3, -0.5, 0.8)).normalize();
            let v = normal.cross(&u);
            let thickness = [1e-4, 1e-3, 5e-3][trial % 3];
            let points: Vec<Point3<f64>> = (0..20)
                .map(|_| {
                    Point3::from(
                        u * rng.random_range(-0.01..0.01)
                            + v * rng.random_range(-0.01..0.01)
                            + normal * rng.random_range(-thickness..thickness),
                    )
                })
                .collect();
            let mut covariance = Matrix3::zeros();
            let c = points.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / 20.0;
            for p in &points {
                covariance += (p.coords - c) * (p.coords - c).transpose();
            }
            let eigen = SymmetricEigen::new(covariance);
            let k = eigen.eigenvalues.imin();
            let expected = eigen.eigenvectors.column(k).into_owned();
            let got = pca_normal(points.iter().copied()).unwrap();
            assert!(
                got.dot(&expected).abs() > 1.0 - 1e-9,
                "trial {trial}: {got:?} vs {expected:?}"
            );
        }
        // A line and a point have no plane.
        let line: Vec<Point3<f64>> = (0..10)
            .map(|i| Point3::new(i as f64, 2.0 * i as f64, 0.0))
            .collect();
        assert!(pca_normal(line.iter().copied()).is_none());
        assert!(pca_normal(std::iter::repeat_n(Point3::new(1.0, 1.0, 1.0), 5)).is_none());
    }

    #[test]
    fn kernels_weigh_as_documented() {
        assert_eq!(kernel_weight(RobustKernel::Tukey, 0.0, 0.01), 1.0);
        assert_eq!(kernel_weight(RobustKernel::Tukey, 0.02, 0.01), 0.0);
        assert!((kernel_weight(RobustKernel::Tukey, 0.005, 0.01) - 0.5625).abs() < 1e-12);
        assert_eq!(kernel_weight(RobustKernel::Huber, 0.005, 0.01), 1.0);
        assert!((kernel_weight(RobustKernel::Huber, -0.04, 0.01) - 0.25).abs() < 1e-12);
    }
}
