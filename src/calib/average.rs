//! Averaging the per-frame camera poses of one camera.
//!
//! Rotations are averaged as unit quaternions by the eigenvector method (Markley et al. 2007):
//! the mean is the eigenvector of `sum q q^T` with the largest eigenvalue, which is the rotation
//! minimising the summed squared chordal distances to the frames' rotations. Unlike averaging
//! quaternion components, it does not depend on each quaternion's sign (q and -q are the same
//! rotation) and always returns a rotation. Translations are averaged arithmetically.

use nalgebra::{Matrix4, Quaternion, UnitQuaternion, Vector3};

use crate::geometry::Pose;

/// The chordal L2 mean of `rotations` (`None` when empty).
fn mean_rotation(rotations: &[UnitQuaternion<f64>]) -> Option<UnitQuaternion<f64>> {
    if rotations.is_empty() {
        return None;
    }
    let mut m = Matrix4::zeros();
    for q in rotations {
        let v = q.quaternion().coords;
        m += v * v.transpose();
    }
    let eig = nalgebra::SymmetricEigen::new(m);
    let (i, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    let v = eig.eigenvectors.column(i);
    // coords are (i, j, k, w).
    Some(UnitQuaternion::from_quaternion(Quaternion::new(
        v[3], v[0], v[1], v[2],
    )))
}

/// The mean of `poses`: chordal mean rotation, arithmetic mean translation.
pub fn mean_pose(poses: &[Pose]) -> Option<Pose> {
    let rotation = mean_rotation(&poses.iter().map(|p| p.rotation).collect::<Vec<_>>())?;
    let t = poses.iter().map(|p| p.translation.vector).sum::<Vector3<f64>>() / poses.len() as f64;
    Some(Pose::from_parts(t.into(), rotation))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::so3_exp;

    #[test]
    fn the_mean_ignores_quaternion_signs_and_sits_between_symmetric_rotations() {
        let base = UnitQuaternion::from_euler_angles(0.3, -1.2, 2.9);
        let d = 0.05;
        let qs: Vec<UnitQuaternion<f64>> = [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y()]
            .iter()
            .map(|a| so3_exp(&(a * d)) * base)
            .collect();
        // Flip two of them: same rotations, opposite quaternions.
        let flipped: Vec<UnitQuaternion<f64>> = qs
            .iter()
            .enumerate()
            .map(|(i, q)| {
                if i % 2 == 0 {
                    UnitQuaternion::new_unchecked(-q.into_inner())
                } else {
                    *q
                }
            })
            .collect();
        let mean = mean_rotation(&flipped).unwrap();
        assert!(mean.angle_to(&base) < 1e-12, "{}", mean.angle_to(&base));
        // Naive component averaging of the flipped set would be far off.
        let naive = flipped
            .iter()
            .map(|q| q.into_inner().coords)
            .sum::<nalgebra::Vector4<f64>>()
            * 0.25;
        assert!(naive.norm() < 0.9);
        assert!(mean_rotation(&[]).is_none());
    }
}
