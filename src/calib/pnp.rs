//! The tag's pose in a camera from its four corners: a planar homography gives the first
//! guess, Levenberg-Marquardt on the corners' reprojection error (pixels, through the full
//! lens model) refines it.
//!
//! Why this way: the homography of four coplanar points is exact for a pinhole camera and
//! needs no starting point, but it minimises an algebraic error and ignores distortion; the
//! refinement minimises what the calibration reports (pixel RMS), so the quality check and the
//! estimate agree. Updates are left perturbations `R <- Exp(w) R, t <- t + v` (the project's
//! chart, `geometry`), with a numerical Jacobian, which keeps the lens model in one place
//! (`Intrinsics::project`).

use nalgebra::{Matrix3, Point2, Point3, SMatrix, SVector, UnitQuaternion, Vector3};

use super::apriltag::TAG_CORNERS;
use super::camera::Intrinsics;
use crate::geometry::{so3_exp, Pose};

/// A refined pose and how well it fits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseFit {
    /// `camera <- tag`.
    pub camera_from_tag: Pose,
    /// RMS over the corners of the pixel distance between detected and projected corner.
    pub rms_px: f64,
}

/// The black square's corners in the tag frame, in the detector's corner order.
pub fn tag_corners(size: f64) -> [Point3<f64>; 4] {
    TAG_CORNERS.map(|c| Point3::new(0.5 * size * c[0], 0.5 * size * c[1], 0.0))
}

/// RMS reprojection error of `object` points seen at `image` pixels from `camera_from_object`
/// (infinite if a point falls behind the camera).
pub fn reprojection_rms(
    intrinsics: &Intrinsics,
    camera_from_object: &Pose,
    object: &[Point3<f64>],
    image: &[Point2<f64>],
) -> f64 {
    let mut sum = 0.0;
    for (o, i) in object.iter().zip(image) {
        match intrinsics.project(&(camera_from_object * o).coords) {
            Some(p) => sum += (p - i).norm_squared(),
            None => return f64::INFINITY,
        }
    }
    (sum / object.len().max(1) as f64).sqrt()
}

/// The homography `H` (3x3, `H[2][2]`-free scale) with `image ~ H (x, y, 1)` for four or more
/// plane points `(x, y)`, by the normalised direct linear transform.
fn homography(plane: &[[f64; 2]], image: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = plane.len();
    if n < 4 || image.len() != n {
        return None;
    }
    // Hartley normalisation of both point sets: centroid at 0, mean distance sqrt(2).
    let norm = |pts: &[[f64; 2]]| -> Matrix3<f64> {
        let (mx, my) = (
            pts.iter().map(|p| p[0]).sum::<f64>() / n as f64,
            pts.iter().map(|p| p[1]).sum::<f64>() / n as f64,
        );
        let d = pts
            .iter()
            .map(|p| ((p[0] - mx).powi(2) + (p[1] - my).powi(2)).sqrt())
            .sum::<f64>()
            / n as f64;
        let s = if d > 1e-15 { 2f64.sqrt() / d } else { 1.0 };
        Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
    };
    let (ta, tb) = (norm(plane), norm(image));
    let mut a = nalgebra::DMatrix::<f64>::zeros(2 * n, 9);
    for k in 0..n {
        let p = ta * Vector3::new(plane[k][0], plane[k][1], 1.0);
        let q = tb * Vector3::new(image[k][0], image[k][1], 1.0);
        let (x, y, u, v) = (p.x / p.z, p.y / p.z, q.x / q.z, q.y / q.z);
        let r0 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let r1 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for c in 0..9 {
            a[(2 * k, c)] = r0[c];
            a[(2 * k + 1, c)] = r1[c];
        }
    }
    // The null vector of A: the eigenvector of A^T A with the smallest eigenvalue (A has 8
    // rows for four points, so its SVD would not return a ninth right singular vector).
    let ata = a.transpose() * &a;
    let eig = nalgebra::SymmetricEigen::new(ata);
    let (i, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let h = eig.eigenvectors.column(i);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let hm = tb.try_inverse()? * hn * ta;
    hm.iter().all(|v| v.is_finite()).then_some(hm)
}

/// The first guess: the pose from the homography between the tag plane and the undistorted,
/// normalised image corners (`H ~ [r1 r2 t]`).
fn homography_pose(intrinsics: &Intrinsics, corners_px: &[Point2<f64>; 4], size: f64) -> Option<Pose> {
    let plane: Vec<[f64; 2]> = tag_corners(size).iter().map(|p| [p.x, p.y]).collect();
    let image: Vec<[f64; 2]> = corners_px
        .iter()
        .map(|c| {
            let n = intrinsics.normalise(c);
            [n.x, n.y]
        })
        .collect();
    let h = homography(&plane, &image)?;
    let (c0, c1, c2) = (
        h.column(0).into_owned(),
        h.column(1).into_owned(),
        h.column(2).into_owned(),
    );
    let mut scale = 2.0 / (c0.norm() + c1.norm());
    // The tag is in front of the camera: t.z > 0.
    if c2.z * scale < 0.0 {
        scale = -scale;
    }
    let (r1, r2, t) = (c0 * scale, c1 * scale, c2 * scale);
    let r3 = r1.cross(&r2);
    // Nearest rotation to [r1 r2 r3] (SVD projection onto SO(3)).
    let m = Matrix3::from_columns(&[r1, r2, r3]);
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u2 = u;
        u2.column_mut(2).neg_mut();
        r = u2 * vt;
    }
    let rot = UnitQuaternion::from_matrix(&r);
    Some(Pose::from_parts(t.into(), rot))
}

/// Levenberg-Marquardt on the reprojection error of `object` seen at `image`, from `start`.
fn refine_pose(
    intrinsics: &Intrinsics,
    object: &[Point3<f64>],
    image: &[Point2<f64>],
    start: &Pose,
) -> PoseFit {
    let problem = Reprojection {
        intrinsics,
        object,
        image,
        n: object.len().min(image.len()),
    };
    let pose = *start;
    let Some(r) = problem.residuals(&pose) else {
        return PoseFit {
            camera_from_tag: pose,
            rms_px: f64::INFINITY,
        };
    };
    let mut state = LmState {
        pose,
        r,
        lambda: 1e-3,
    };
    for _ in 0..100 {
        let Some((jtj, jtr)) = problem.normal_equations(&state.pose, &state.r) else {
            break;
        };
        let current = cost(&state.r);
        let improved = problem.damped_step(&jtj, &jtr, current, &mut state);
        if !improved || (current - cost(&state.r)) < 1e-14 * current.max(1e-30) {
            break;
        }
    }
    PoseFit {
        camera_from_tag: state.pose,
        rms_px: (cost(&state.r) / problem.n.max(1) as f64).sqrt(),
    }
}

/// The least-squares problem: the first `n` object points against their image pixels.
struct Reprojection<'a> {
    intrinsics: &'a Intrinsics,
    object: &'a [Point3<f64>],
    image: &'a [Point2<f64>],
    n: usize,
}

/// Where Levenberg-Marquardt stands: the pose, its residuals and the damping.
struct LmState {
    pose: Pose,
    r: Vec<f64>,
    lambda: f64,
}

/// The sum of squared residuals.
fn cost(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum::<f64>()
}

/// `pose` moved by `d` = (v, w) in the project's chart: `R <- Exp(w) R, t <- t + v`.
fn perturb(pose: &Pose, d: &SVector<f64, 6>) -> Pose {
    let w = Vector3::new(d[3], d[4], d[5]);
    Pose::from_parts(
        (pose.translation.vector + Vector3::new(d[0], d[1], d[2])).into(),
        so3_exp(&w) * pose.rotation,
    )
}

impl Reprojection<'_> {
    /// Projected minus detected pixel, x and y per point; `None` if a point is behind the camera.
    fn residuals(&self, pose: &Pose) -> Option<Vec<f64>> {
        let mut r = Vec::with_capacity(2 * self.n);
        for k in 0..self.n {
            let p = self.intrinsics.project(&(pose * self.object[k]).coords)?;
            r.push(p.x - self.image[k].x);
            r.push(p.y - self.image[k].y);
        }
        Some(r)
    }

    /// `J^T J` and `J^T r` at `pose` with residuals `r`, from a numerical Jacobian (central
    /// differences); `None` if a perturbed pose puts a point behind the camera.
    fn normal_equations(&self, pose: &Pose, r: &[f64]) -> Option<(SMatrix<f64, 6, 6>, SVector<f64, 6>)> {
        let mut jtj = SMatrix::<f64, 6, 6>::zeros();
        let mut jtr = SVector::<f64, 6>::zeros();
        let mut cols: Vec<Vec<f64>> = Vec::with_capacity(6);
        for j in 0..6 {
            // 1e-7 m and 1e-7 rad: far above rounding, far below the curvature's scale.
            let step = 1e-7;
            let mut d = SVector::<f64, 6>::zeros();
            d[j] = step;
            let (Some(rp), Some(rm)) = (
                self.residuals(&perturb(pose, &d)),
                self.residuals(&perturb(pose, &(-d))),
            ) else {
                return None;
            };
            cols.push(rp.iter().zip(&rm).map(|(a, b)| (a - b) / (2.0 * step)).collect());
        }
        for a in 0..6 {
            jtr[a] = cols[a].iter().zip(r).map(|(x, y)| x * y).sum();
            for b in 0..6 {
                jtj[(a, b)] = cols[a].iter().zip(&cols[b]).map(|(x, y)| x * y).sum();
            }
        }
        Some((jtj, jtr))
    }

    /// Tries up to ten dampings, raising `lambda` after each failure, and takes the first step
    /// that lowers the cost below `current`. Whether it made real progress (a step that is not
    /// vanishingly small).
    fn damped_step(
        &self,
        jtj: &SMatrix<f64, 6, 6>,
        jtr: &SVector<f64, 6>,
        current: f64,
        state: &mut LmState,
    ) -> bool {
        for _ in 0..10 {
            let mut damped = *jtj;
            for k in 0..6 {
                damped[(k, k)] += state.lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(step) = damped.cholesky().map(|c| c.solve(&(-jtr))) else {
                state.lambda *= 10.0;
                continue;
            };
            let candidate = perturb(&state.pose, &step);
            if let Some(rc) = self.residuals(&candidate) {
                if cost(&rc) < current {
                    state.pose = candidate;
                    state.r = rc;
                    state.lambda = (state.lambda * 0.3).max(1e-9);
                    // Written as the negation so that a NaN step still counts as progress.
                    let vanishing = step.norm() < 1e-12;
                    return !vanishing;
                }
            }
            state.lambda *= 10.0;
        }
        false
    }
}

/// The tag's pose from one detection: homography start, then refinement.
pub fn tag_pose(intrinsics: &Intrinsics, corners_px: &[[f64; 2]; 4], size: f64) -> Option<PoseFit> {
    let corners = corners_px.map(|c| Point2::new(c[0], c[1]));
    let start = homography_pose(intrinsics, &corners, size)?;
    let fit = refine_pose(intrinsics, &tag_corners(size), &corners, &start);
    fit.rms_px.is_finite().then_some(fit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::camera::Distortion;
    use crate::geometry::pose_from_xyz_rpy;

    #[test]
    fn exact_corners_give_the_exact_pose_with_and_without_distortion() {
        for distortion in [
            Distortion::None,
            Distortion::PlumbBob([-0.05, 0.06, 0.0004, -0.0005, -0.02]),
        ] {
            let k = Intrinsics {
                distortion,
                ..Intrinsics::pinhole(1280, 720, 640.0, 640.0, 640.0, 360.0)
            };
            let truth = pose_from_xyz_rpy([0.05, -0.03, 0.9], [2.6, 0.3, 0.4]);
            let corners = tag_corners(0.16).map(|c| {
                let p = k.project(&(truth * c).coords).unwrap();
                [p.x, p.y]
            });
            let fit = tag_pose(&k, &corners, 0.16).unwrap();
            assert!(fit.rms_px < 1e-6, "{}", fit.rms_px);
            assert!((fit.camera_from_tag.translation.vector - truth.translation.vector).norm() < 1e-7);
            assert!(fit.camera_from_tag.rotation.angle_to(&truth.rotation) < 1e-7);
        }
    }
}
