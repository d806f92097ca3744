//! Plane normals by PCA, and the ICP target's normals computed on first use.

use std::sync::OnceLock;

use nalgebra::{Matrix3, Point3, Vector3};

use super::IcpParams;
use super::IcpTarget;
use crate::cloud::index::PointIndex;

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
pub(super) struct Target<'a> {
    pub(super) points: &'a [Point3<f64>],
    pub(super) index: PointIndex,
    neighbours: usize,
    /// Normals are turned to face this point when given.
    viewpoint: Option<Point3<f64>>,
    /// Known normals, else filled on first use (`None` inside: no plane there); shared by the
    /// matching threads.
    normals: Vec<OnceLock<Option<Vector3<f64>>>>,
}

impl Target<'_> {
    pub(super) fn normal(&self, i: usize) -> Option<Vector3<f64>> {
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

impl<'a> Target<'a> {
    /// The target of `target`, with its known normals and a k-d tree over its points.
    pub(super) fn new(target: &IcpTarget<'a>, cfg: &IcpParams) -> Target<'a> {
        let known = target.known_normals.filter(|k| k.len() == target.points.len());
        Target {
            points: target.points,
            index: PointIndex::new(target.points),
            neighbours: cfg.normal_neighbours.max(3),
            viewpoint: target.viewpoint,
            normals: (0..target.points.len())
                .map(|i| match known.and_then(|k| k[i]) {
                    Some(n) => OnceLock::from(Some(n)),
                    None => OnceLock::new(),
                })
                .collect(),
        }
    }
}
