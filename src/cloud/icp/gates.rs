//! Whether an ICP result is trusted: its fitness, residuals, correction, constraint and cost
//! drop, measured on the source as given.

use nalgebra::{Matrix6, Point3, SymmetricEigen, Vector3, Vector6};

use super::iterations::{Alignment, Iterations};
use super::normals::Target;
use super::IcpParams;
use super::{IcpRejection, IcpResult};
use crate::geometry::Pose;

impl Alignment<'_> {
    /// Fitness, RMSE, constraint and cost of `correction` (and the cost of none), and the gates,
    /// after the iterations `fit`. With source normals, a match whose normals disagree (as in the
    /// iterations: signed when `signed`) counts towards the fitness but not the RMSE or the
    /// constraint: the two faces of a thin wall, each seen by one camera, lie within the inlier
    /// distance of each other but constrain nothing.
    pub(super) fn evaluate(&self, correction: Pose, fit: &Iterations) -> IcpResult {
        let (source, cfg) = (self.source, self.cfg);
        let on_fit = self.matches_at(&correction);
        // What the extrinsics as they are (no correction at all) score on the same terms.
        let extrinsics_cost = self.matches_at(&Pose::identity()).cost;
        let (matches, inliers) = (on_fit.matches, on_fit.inliers);
        let fitness = inliers as f64 / source.len() as f64;
        let rmse = if matches.is_empty() {
            0.0
        } else {
            (matches.iter().map(|m| m.2 * m.2).sum::<f64>() / matches.len() as f64).sqrt()
        };
        let constraint = constraint_share(&matches);
        // How far the correction moves the source points (RMS).
        let moved = (source
            .iter()
            .map(|p| (correction * p - p).norm_squared())
            .sum::<f64>()
            / source.len().max(1) as f64)
            .sqrt();
        let mut result = IcpResult {
            correction,
            fitness,
            rmse,
            inliers,
            iterations: fit.iterations,
            converged: fit.converged,
            constraint,
            cost: on_fit.cost,
            extrinsics_cost,
            moved,
            rejection: None,
        };
        result.rejection = first_failed_gate(&result, cfg, fit.last_step);
        result
    }
}

/// The first gate `result` fails, `last_step` being the iterations' last step.
fn first_failed_gate(result: &IcpResult, cfg: &IcpParams, last_step: (f64, f64)) -> Option<IcpRejection> {
    let IcpResult {
        correction,
        fitness,
        rmse,
        inliers,
        iterations,
        converged,
        constraint,
        cost,
        extrinsics_cost,
        moved,
        ..
    } = *result;
    // The cost drop the correction must buy for its move. The cost is truncated at the final
    // distance, so past twice that a larger move can buy no more: the drop asked for stops
    // growing there.
    let min_drop = cfg.min_cost_drop * moved.min(2.0 * cfg.final_max_distance) / 0.01;
    let t = correction.translation.vector.norm();
    let r = correction.rotation.angle();
    if inliers == 0 {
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
    } else if extrinsics_cost - cost < min_drop {
        Some(IcpRejection::NoImprovement {
            extrinsics_cost,
            cost,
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
    }
}

/// The matches of `source` moved by `correction`: inliers within the final distance, those of
/// them whose normals agree (point, target normal, residual), and the fit's truncated cost.
pub(super) struct Matches {
    inliers: usize,
    pub(super) matches: Vec<(Point3<f64>, Vector3<f64>, f64)>,
    cost: f64,
}

/// See [`Matches`]. The cost is the mean over every source point of its squared point-to-plane
/// residual over the squared final distance, 1 for a point without an agreeing match: the
/// quantity ICP lowers, on terms that do not depend on where the iterations started.
pub(super) fn matches_at(
    source: &[Point3<f64>],
    source_normals: Option<&[Vector3<f64>]>,
    signed: bool,
    target: &Target<'_>,
    cfg: &IcpParams,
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
pub(super) fn constraint_share(matches: &[(Point3<f64>, Vector3<f64>, f64)]) -> f64 {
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
