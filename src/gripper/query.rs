//! The fixed points the learned model looks features up at, per gripper, in its TCP frame.
//!
//! The model sees a gripper only through the tri-plane features at these points, so they must
//! cover what decides a grasp: the space between the pads (is there material to close on?), the
//! fingers' outer faces and the palm face (is there material in the way?). Both the training data
//! (written into its manifest) and the model's manifest carry them, so a model trained for one
//! gripper geometry can be recognised when the configuration describes another.

use nalgebra::Point3;

use super::Gripper;

/// Query points per gripper: 2 across the pad width x 4 across the jaws x 3 along the approach.
pub const QUERY_POINTS: usize = 24;

/// The gripper's query points in its TCP frame, metres, in a fixed order (x fastest, then y,
/// then z).
pub fn query_points(g: &Gripper) -> Vec<Point3<f64>> {
    let s = g.spec();
    let half_open = 0.5 * s.max_opening;
    // Two columns between the pads, one through each finger's middle.
    let ys = [
        -(half_open + 0.5 * s.finger_thickness),
        -half_open / 3.0,
        half_open / 3.0,
        half_open + 0.5 * s.finger_thickness,
    ];
    let xs = [-0.5 * s.finger_width, 0.5 * s.finger_width];
    // Fingertips, the TCP (pad centres) and the palm face.
    let zs = [g.fingertip_z(), 0.0, g.palm_face_z()];
    let mut out = Vec::with_capacity(QUERY_POINTS);
    for &z in &zs {
        for &y in &ys {
            for &x in &xs {
                out.push(Point3::new(x, y, z));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    #[test]
    fn query_points_span_the_jaws_and_reach_the_palm_face() {
        let cfg = Config::load(std::path::Path::new("config/dagdiff.yaml")).unwrap();
        for arm in &cfg.arms {
            let g = Gripper::new(&arm.gripper);
            let q = query_points(&g);
            assert_eq!(q.len(), QUERY_POINTS);
            let max_y = q.iter().map(|p| p.y).fold(f64::MIN, f64::max);
            assert!(max_y > 0.5 * g.max_opening(), "outer column inside the jaws");
            let min_z = q.iter().map(|p| p.z).fold(f64::MAX, f64::min);
            assert!((min_z - g.palm_face_z()).abs() < 1e-12);
        }
    }
}
