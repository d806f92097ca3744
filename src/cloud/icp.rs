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

use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

use nalgebra::{Matrix3, Matrix6, Point3, SymmetricEigen, Translation3, Vector3, Vector6};

use super::index::PointIndex;

use crate::geometry::{so3_exp, Pose};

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
pub struct IcpConfig {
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

impl Default for IcpConfig {
    fn default() -> Self {
        IcpConfig {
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

/// Unit normal of the plane through `points` (PCA), `None` when they span no plane.
pub(crate) fn pca_normal(points: impl Iterator<Item = Point3<f64>> + Clone) -> Option<Vector3<f64>> {
    let (sum, n) = points
        .clone()
        .fold((Vector3::zeros(), 0usize), |(s, n), p| (s + p.coords, n + 1));
    if n < 3 {
        return None;
    }
    let c = sum / n as f64;
    let mut covariance = Matrix3::zeros();
    for p in points {
        let d = p.coords - c;
        covariance += d * d.transpose();
    }
    plane_normal_of_covariance(&covariance)
}

/// The eigenvector of the smallest eigenvalue of a symmetric positive semi-definite 3 x 3
/// matrix (a scatter matrix), `None` when its two largest eigenvalues are not both clearly
/// positive (the points lie on a line or at a point). Closed form (the trigonometric solution
/// of the characteristic cubic, then the cross product of two rows of `C - lambda I`): normals
/// are computed for every fused point and every ICP match, and an iterative eigensolver costs
/// ten times as much.
pub(crate) fn plane_normal_of_covariance(c: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let scale = c.abs().max();
    if scale.is_nan() || scale <= 0.0 {
        return None;
    }
    let a = c / scale;
    let q = a.trace() / 3.0;
    let off = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
    let p2 = (a[(0, 0)] - q).powi(2) + (a[(1, 1)] - q).powi(2) + (a[(2, 2)] - q).powi(2) + 2.0 * off;
    let p = (p2 / 6.0).sqrt();
    if p <= 1e-15 {
        // Isotropic: every direction is an eigenvector, and no plane stands out.
        return None;
    }
    let b = (a - Matrix3::identity() * q) / p;
    let r = (0.5 * b.determinant()).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let largest = q + 2.0 * p * phi.cos();
    let smallest = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    let middle = 3.0 * q - largest - smallest;
    // A line (or a point) has no plane: its two smallest spreads are both near zero.
    if middle <= 1e-12 * largest.max(f64::MIN_POSITIVE) {
        return None;
    }
    let m = a - Matrix3::identity() * smallest;
    let rows = [m.row(0).transpose(), m.row(1).transpose(), m.row(2).transpose()];
    let candidates = [
        rows[0].cross(&rows[1]),
        rows[0].cross(&rows[2]),
        rows[1].cross(&rows[2]),
    ];
    let best = candidates
        .iter()
        .max_by(|x, y| x.norm_squared().total_cmp(&y.norm_squared()))
        .expect("three candidates");
    best.try_normalize(1e-300)
}

/// Target points, their k-d tree and the normals computed so far.
struct Target<'a> {
    points: &'a [Point3<f64>],
    index: PointIndex,
    neighbours: usize,
    /// Normals are turned to face this point when given.
    viewpoint: Option<Point3<f64>>,
    /// Known normals, else filled on first use (`None` inside: no plane there); shared by the
    /// matching threads.
    normals: Vec<OnceLock<Option<Vector3<f64>>>>,
}

impl Target<'_> {
    fn normal(&self, i: usize) -> Option<Vector3<f64>> {
        *self.normals[i].get_or_init(|| {
            let near = self.index.knn(&self.points[i], self.neighbours);
            let mut n = pca_normal(near.iter().map(|&j| self.points[j]));
            if let (Some(normal), Some(view)) = (n.as_mut(), self.viewpoint) {
                if normal.dot(&(view - self.points[i])) < 0.0 {
                    *normal = -*normal;
                }
            }
            n
        })
    }
}

/// The point-to-plane normal equations of one iteration: `h`, `g`, the summed weight and the
/// number of matches.
#[derive(Clone, Copy)]
struct NormalEquations {
    h: Matrix6<f64>,
    g: Vector6<f64>,
    weight: f64,
    matched: usize,
}

impl NormalEquations {
    fn zero() -> Self {
        NormalEquations {
            h: Matrix6::zeros(),
            g: Vector6::zeros(),
            weight: 0.0,
            matched: 0,
        }
    }

    fn add(self, other: Self) -> Self {
        NormalEquations {
            h: self.h + other.h,
            g: self.g + other.g,
            weight: self.weight + other.weight,
            matched: self.matched + other.matched,
        }
    }
}

/// Runs `work` over `0..n` in up to two contiguous halves on scoped threads (this is the
/// machine's core count; more threads only add start-up cost at these sizes) and sums.
fn split_sum(n: usize, work: impl Fn(std::ops::Range<usize>) -> NormalEquations + Sync) -> NormalEquations {
    if n < 512 {
        return work(0..n);
    }
    let half = n / 2;
    std::thread::scope(|scope| {
        let work = &work;
        let first = scope.spawn(move || work(0..half));
        let second = work(half..n);
        first.join().expect("ICP matching thread").add(second)
    })
}

fn kernel_weight(kernel: RobustKernel, residual: f64, width: f64) -> f64 {
    let r = residual.abs();
    match kernel {
        RobustKernel::Tukey => {
            if r >= width {
                0.0
            } else {
                let u = 1.0 - (r / width).powi(2);
                u * u
            }
        }
        RobustKernel::Huber => {
            if r <= width {
                1.0
            } else {
                width / r
            }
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
    cfg: &IcpConfig,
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
    cfg: &IcpConfig,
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

/// In the final stage the weakest direction's constraint (the gate's measure) is checked every
/// this many iterations.
const DEGENERATE_CHECK_EVERY: usize = 5;
/// Below this fraction of `min_constraint` the iterations stop and the gates decide. Geometry
/// that constrains a direction this little (edge faces seen only edge-on, a slab's top alone)
/// ends under the gate wherever the fit goes, and its remaining iterations, up to all of
/// `max_iterations`, buy nothing. No correction is ever applied because of the stop: it leaves
/// the fit unconverged, and the gates refuse an unconverged fit.
const DEGENERATE_STOP: f64 = 0.5;

/// The ICP iterations on `source` (already at the initial guess), then the gates on the whole
/// correction (`correction * initial`, evaluated on `original`).
fn refine(
    source: &[Point3<f64>],
    source_normals: Option<&[Vector3<f64>]>,
    target: &IcpTarget<'_>,
    cfg: &IcpConfig,
    original: (&[Point3<f64>], Option<&[Vector3<f64>]>),
    initial: &Pose,
) -> IcpResult {
    let target_viewpoint = target.viewpoint;
    if source.is_empty() || target.points.len() < 3 {
        return IcpResult::rejected(IcpRejection::NoOverlap {
            max_distance: cfg.initial_max_distance,
        });
    }
    let known = target.known_normals.filter(|k| k.len() == target.points.len());
    let target = Target {
        points: target.points,
        index: PointIndex::new(target.points),
        neighbours: cfg.normal_neighbours.max(3),
        viewpoint: target_viewpoint,
        normals: (0..target.points.len())
            .map(|i| match known.and_then(|k| k[i]) {
                Some(n) => OnceLock::from(Some(n)),
                None => OnceLock::new(),
            })
            .collect(),
    };
    let mut correction = Pose::identity();
    let mut max_distance = cfg.initial_max_distance.max(cfg.final_max_distance);
    let mut converged = false;
    let mut iterations = 0;
    // Iterations at the final distance that did not converge.
    let mut fine_iterations = 0;
    let mut last_step = (f64::INFINITY, f64::INFINITY);
    let min_normal_cos = cfg.max_normal_angle.cos();
    let initial_centre = source.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / source.len() as f64;
    let source_normals = source_normals.filter(|n| n.len() == source.len());
    while iterations < cfg.max_iterations {
        iterations += 1;
        // Rotating about the moved source's centroid keeps rotation and translation apart.
        let centre = source
            .iter()
            .fold(Vector3::zeros(), |s, p| s + (correction * p).coords)
            / source.len() as f64;
        // Rotations times this radius are lengths, comparable with translations.
        let radius = (source
            .iter()
            .map(|p| ((correction * p).coords - centre).norm_squared())
            .sum::<f64>()
            / source.len() as f64)
            .sqrt()
            .max(1e-6);
        let target = &target;
        // The coarse stages only need to bring the clouds within the next, halved distance:
        // a third of the points does that as well, for a third of the queries.
        let stride = if max_distance > 2.0 * cfg.final_max_distance {
            3
        } else {
            1
        };
        let equations = split_sum(source.len(), |range| {
            let mut eq = NormalEquations::zero();
            for i in range.filter(|i| i % stride == 0) {
                let q = correction * source[i];
                let (j, distance) = target.index.nearest(&q);
                if distance > max_distance {
                    continue;
                }
                let Some(n) = target.normal(j) else { continue };
                if let Some(normals) = source_normals {
                    let agreement = (correction.rotation * normals[i]).dot(&n);
                    let agreement = if target_viewpoint.is_some() {
                        agreement
                    } else {
                        agreement.abs()
                    };
                    if agreement < min_normal_cos {
                        continue;
                    }
                }
                let residual = n.dot(&(q - target.points[j]));
                let w = kernel_weight(cfg.kernel, residual, max_distance);
                if w <= 0.0 {
                    continue;
                }
                // d residual / d (dt, dw) for q <- Exp(dw) (q - centre) + centre + dt.
                let qn = (q.coords - centre).cross(&n) / radius;
                let jac = Vector6::new(n.x, n.y, n.z, qn.x, qn.y, qn.z);
                eq.h += jac * jac.transpose() * w;
                eq.g += jac * (w * residual);
                eq.weight += w;
                eq.matched += 1;
            }
            eq
        });
        let NormalEquations {
            h,
            g,
            weight: total_weight,
            matched,
        } = equations;
        if matched == 0 {
            return IcpResult {
                iterations,
                ..IcpResult::rejected(IcpRejection::NoOverlap { max_distance })
            };
        }
        // A prior pulls the total correction towards zero (Tikhonov, in the scaled chart): along
        // a direction the matches barely constrain, the wrong matches of the wide early
        // distances, not the geometry, would set the step and the fit would slide (a drum spun
        // about its axis); the prior keeps it at the initial guess there instead.
        let mu = cfg.prior_weight * total_weight;
        let offset_t = correction * Point3::from(initial_centre) - Point3::from(initial_centre);
        let offset_w = crate::geometry::so3_log(&correction.rotation) * radius;
        let prior = Vector6::new(
            offset_t.x, offset_t.y, offset_t.z, offset_w.x, offset_w.y, offset_w.z,
        );
        let Some(mut step) = (h + Matrix6::identity() * mu)
            .cholesky()
            .map(|c| c.solve(&(-(g + prior * mu))))
        else {
            break;
        };
        step.fixed_rows_mut::<3>(3).unscale_mut(radius);
        let dt = Vector3::new(step[0], step[1], step[2]);
        let dw = Vector3::new(step[3], step[4], step[5]);
        correction = Translation3::from(centre + dt)
            * Pose::from_parts(Translation3::identity(), so3_exp(&dw))
            * Translation3::from(-centre)
            * correction;
        last_step = (dt.norm(), dw.norm());
        let small = |scale: f64| {
            last_step.0 < scale * cfg.convergence_translation
                && last_step.1 < scale * cfg.convergence_rotation
        };
        if max_distance > cfg.final_max_distance {
            // Coarse stages need only settle roughly (steps under 3 mm with the defaults)
            // before the distance tightens.
            if small(30.0) {
                max_distance = (0.5 * max_distance).max(cfg.final_max_distance);
            }
        } else if small(1.0) {
            converged = true;
            break;
        } else {
            fine_iterations += 1;
            if fine_iterations % DEGENERATE_CHECK_EVERY == 0 {
                let matches = matches_at(
                    source,
                    source_normals,
                    target_viewpoint.is_some(),
                    target,
                    cfg,
                    &correction,
                );
                if constraint_share(&matches.matches) < DEGENERATE_STOP * cfg.min_constraint {
                    break;
                }
            }
        }
    }
    evaluate(
        original.0,
        original.1.filter(|n| n.len() == original.0.len()),
        target_viewpoint.is_some(),
        &target,
        cfg,
        correction * initial,
        iterations,
        converged,
        last_step,
    )
}

/// Fitness, RMSE, constraint and cost of `correction` (and the cost of none), and the gates.
/// With `source_normals`, a match whose normals disagree (as in the iterations: signed when
/// `signed`) counts towards the fitness but not the RMSE or the constraint: the two faces of a
/// thin wall, each seen by one camera, lie within the inlier distance of each other but
/// constrain nothing.
#[allow(clippy::too_many_arguments)]
fn evaluate(
    source: &[Point3<f64>],
    source_normals: Option<&[Vector3<f64>]>,
    signed: bool,
    target: &Target<'_>,
    cfg: &IcpConfig,
    correction: Pose,
    iterations: usize,
    converged: bool,
    last_step: (f64, f64),
) -> IcpResult {
    let fit = matches_at(source, source_normals, signed, target, cfg, &correction);
    // What the extrinsics as they are (no correction at all) score on the same terms.
    let extrinsics_cost = matches_at(source, source_normals, signed, target, cfg, &Pose::identity()).cost;
    let (matches, inliers) = (fit.matches, fit.inliers);
    let fitness = inliers as f64 / source.len() as f64;
    let rmse = if matches.is_empty() {
        0.0
    } else {
        (matches.iter().map(|m| m.2 * m.2).sum::<f64>() / matches.len() as f64).sqrt()
    };
    let constraint = constraint_share(&matches);
    // How far the correction moves the source points (RMS), and the cost drop it must buy for
    // that. The cost is truncated at the final distance, so past twice that a larger move can
    // buy no more: the drop asked for stops growing there.
    let moved = (source
        .iter()
        .map(|p| (correction * p - p).norm_squared())
        .sum::<f64>()
        / source.len().max(1) as f64)
        .sqrt();
    let min_drop = cfg.min_cost_drop * moved.min(2.0 * cfg.final_max_distance) / 0.01;
    let t = correction.translation.vector.norm();
    let r = correction.rotation.angle();
    let rejection = if inliers == 0 {
        Some(IcpRejection::NoOverlap {
            max_distance: cfg.final_max_distance,
        })
    } else if fitness < cfg.min_fitness {
        Some(IcpRejection::LowFitness {
            fitness,
            min: cfg.min_fitness,
        })
    } else if rmse > cfg.max_rmse {
        Some(IcpRejection::HighRmse {
            rmse,
            max: cfg.max_rmse,
        })
    } else if t > cfg.max_correction_translation || r > cfg.max_correction_rotation {
        Some(IcpRejection::LargeCorrection {
            translation: t,
            rotation_deg: r.to_degrees(),
            max_translation: cfg.max_correction_translation,
            max_rotation_deg: cfg.max_correction_rotation.to_degrees(),
        })
    } else if constraint < cfg.min_constraint {
        Some(IcpRejection::Degenerate {
            constraint,
            min: cfg.min_constraint,
        })
    } else if extrinsics_cost - fit.cost < min_drop {
        Some(IcpRejection::NoImprovement {
            extrinsics_cost,
            cost: fit.cost,
            moved,
            min: min_drop,
        })
    } else if !converged {
        Some(IcpRejection::NotConverged {
            iterations,
            step_translation: last_step.0,
            step_rotation: last_step.1,
        })
    } else {
        None
    };
    IcpResult {
        correction,
        fitness,
        rmse,
        inliers,
        iterations,
        converged,
        constraint,
        cost: fit.cost,
        extrinsics_cost,
        moved,
        rejection,
    }
}

/// The matches of `source` moved by `correction`: inliers within the final distance, those of
/// them whose normals agree (point, target normal, residual), and the fit's truncated cost.
struct Matches {
    inliers: usize,
    matches: Vec<(Point3<f64>, Vector3<f64>, f64)>,
    cost: f64,
}

/// See [`Matches`]. The cost is the mean over every source point of its squared point-to-plane
/// residual over the squared final distance, 1 for a point without an agreeing match: the
/// quantity ICP lowers, on terms that do not depend on where the iterations started.
fn matches_at(
    source: &[Point3<f64>],
    source_normals: Option<&[Vector3<f64>]>,
    signed: bool,
    target: &Target<'_>,
    cfg: &IcpConfig,
    correction: &Pose,
) -> Matches {
    let mut matches: Vec<(Point3<f64>, Vector3<f64>, f64)> = Vec::new();
    let mut inliers = 0usize;
    let min_normal_cos = cfg.max_normal_angle.cos();
    let d = cfg.final_max_distance;
    let mut cost = 0.0;
    for (i, p) in source.iter().enumerate() {
        let q = correction * p;
        let (j, distance) = target.index.nearest(&q);
        if distance > d {
            cost += 1.0;
            continue;
        }
        inliers += 1;
        let agreeing = target.normal(j).filter(|n| {
            source_normals.is_none_or(|normals| {
                let agreement = (correction.rotation * normals[i]).dot(n);
                (if signed { agreement } else { agreement.abs() }) >= min_normal_cos
            })
        });
        let Some(n) = agreeing else {
            cost += 1.0;
            continue;
        };
        let residual = n.dot(&(q - target.points[j]));
        cost += (residual / d).powi(2).min(1.0);
        matches.push((q, n, residual));
    }
    Matches {
        inliers,
        matches,
        cost: cost / source.len().max(1) as f64,
    }
}

/// The smallest eigenvalue of the point-to-plane normal equations over the matches (about their
/// centroid, rotations scaled by their RMS radius so both kinds of motion are lengths), per match.
fn constraint_share(matches: &[(Point3<f64>, Vector3<f64>, f64)]) -> f64 {
    if matches.len() < 6 {
        return 0.0;
    }
    let n = matches.len() as f64;
    let centroid = matches.iter().fold(Vector3::zeros(), |s, m| s + m.0.coords) / n;
    let radius = (matches
        .iter()
        .map(|m| (m.0.coords - centroid).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt();
    if radius.is_nan() || radius <= 0.0 {
        return 0.0;
    }
    let mut h = Matrix6::zeros();
    for (q, normal, _) in matches {
        let lever = (q.coords - centroid).cross(normal) / radius;
        let jac = Vector6::new(normal.x, normal.y, normal.z, lever.x, lever.y, lever.z);
        h += jac * jac.transpose();
    }
    SymmetricEigen::new(h).eigenvalues.min().max(0.0) / n
}

#[cfg(test)]
mod tests {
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

    fn config() -> IcpConfig {
        IcpConfig::default()
    }

    #[test]
    fn recovers_a_known_misalignment() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let target = scene(&mut rng, 1500);
        let truth = pose_from_xyz_rpy([0.012, -0.008, 0.006], [0.02, -0.015, 0.025]);
        // The source is a fresh sampling of the same surfaces, moved by truth^-1.
        let source: Vec<Point3<f64>> = scene(&mut rng, 500).iter().map(|p| truth.inverse() * p).collect();
        for kernel in [RobustKernel::Tukey, RobustKernel::Huber] {
            let result = icp(&source, None, &target, None, &IcpConfig { kernel, ..config() });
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
        let cfg = IcpConfig {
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
