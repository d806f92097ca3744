//! The table: each camera's table plane (fitted by RANSAC, laid onto the reference camera's
//! to start ICP, and removed), and the table top's edge faces, which anchor ICP.

use nalgebra::{Point3, Vector3};

use super::params::{FusionParams, TableTopParams};
use super::region::Region;
use super::voxels::fast_voxel_downsample;
use crate::cloud::filters::segment_plane;
use crate::geometry::Pose;

/// A plane `normal . p + offset = 0`: unit normal and offset.
pub(super) type Plane = (Vector3<f64>, f64);

/// The table plane from a sample of one camera's low points (RANSAC; the plane z = 0 when none
/// tilted less than 20 deg is found).
pub(super) fn fit_table(low_sample: &[Point3<f64>], cfg: &FusionParams) -> Plane {
    segment_plane(low_sample, cfg.table_threshold, cfg.table_iterations, 0)
        .filter(|plane| plane.normal.z > 20f64.to_radians().cos())
        .map_or((Vector3::z(), 0.0), |plane| (plane.normal, plane.offset))
}

/// The rigid motion that lays `plane` onto `reference` (both `normal . p + offset = 0`): the
/// shortest rotation between their normals, about the point of `plane` under the object
/// region's centre (so the object barely moves sideways), then the shift along the normal.
/// Thousands of table points fix the height, roll and pitch of a camera far better than the
/// object's overlap does, and ICP then starts with only the slides and the yaw to find.
pub(super) fn table_alignment(plane: &Plane, reference: &Plane, region: &Option<Region>) -> Pose {
    let (n, d) = *plane;
    let (n_ref, d_ref) = *reference;
    let centre = region.as_ref().map_or(Point3::origin(), |(lo, hi)| {
        Point3::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), 0.0)
    });
    // The foot of the centre on `plane`.
    let pivot = centre - n * (n.dot(&centre.coords) + d);
    let rotation = nalgebra::UnitQuaternion::rotation_between(&n, &n_ref).unwrap_or_default();
    let turned = Pose::from_parts((pivot.coords - rotation * pivot.coords).into(), rotation);
    // After turning, the pivot is still on the plane, now with normal n_ref: shift onto the
    // reference plane along its normal.
    let height = n_ref.dot(&pivot.coords) + d_ref;
    Pose::from_parts((-n_ref * height).into(), nalgebra::UnitQuaternion::identity()) * turned
}

/// The voxel grid of the points on the table's edge faces: those more than twice the table
/// threshold below the camera's own table plane (nothing else in the workspace is below it),
/// in the workspace or `beyond` it.
pub(super) fn table_edge_voxels(
    low: &[Point3<f64>],
    beyond: &[Point3<f64>],
    plane: &Plane,
    cfg: &FusionParams,
    voxel: f64,
) -> Vec<Point3<f64>> {
    let below: Vec<Point3<f64>> = low
        .iter()
        .chain(beyond)
        .filter(|p| plane.0.dot(&p.coords) + plane.1 < -2.0 * cfg.table_threshold)
        .copied()
        .collect();
    fast_voxel_downsample(&below, voxel)
}

/// Points on the known table top's four edge faces, one per `voxel` square, each with its
/// face's outward normal: over the heights where a camera's own edge points lie (more than
/// twice the table threshold below the top, see [`table_edge_voxels`]).
pub(super) fn table_edge_model(
    table: &TableTopParams,
    cfg: &FusionParams,
    voxel: f64,
) -> Vec<(Point3<f64>, Vector3<f64>)> {
    let half = [0.5 * table.size[0], 0.5 * table.size[1]];
    let top_gap = 2.0 * cfg.table_threshold;
    let heights: Vec<f64> = (0..)
        .map(|k| -table.thickness + (k as f64 + 0.5) * voxel)
        .take_while(|z| *z < -top_gap)
        .collect();
    let mut faces = Vec::new();
    // The two faces across x (at x = centre -+ half, running along y), then the two across y.
    for axis in 0..2 {
        let along = 1 - axis;
        let steps = (table.size[along] / voxel).floor() as usize;
        for side in [-1.0, 1.0] {
            let mut normal = Vector3::zeros();
            normal[axis] = side;
            for k in 0..=steps {
                for &z in &heights {
                    let mut p = Point3::new(0.0, 0.0, z);
                    p[axis] = table.centre[axis] + side * half[axis];
                    p[along] = table.centre[along] - half[along] + k as f64 * voxel;
                    faces.push((p, normal));
                }
            }
        }
    }
    faces
}

/// The points more than `threshold` above `plane`.
fn above_plane(points: &[Point3<f64>], plane: &Plane, threshold: f64) -> Vec<Point3<f64>> {
    points
        .iter()
        .filter(|p| plane.0.dot(&p.coords) + plane.1 > threshold)
        .copied()
        .collect()
}

/// Each camera's own table plane, fitted again to its sample (now ICP-corrected), and the
/// camera's voxels more than the table threshold above it.
pub(super) fn remove_tables(
    samples: &[Vec<Point3<f64>>],
    voxels: &[Vec<Point3<f64>>],
    cfg: &FusionParams,
) -> (Vec<Plane>, Vec<Vec<Point3<f64>>>) {
    // Each camera's own table plane: a camera whose calibration ICP could not fix sees the
    // table tilted, and one shared plane would leave a wedge of its table behind.
    let table_planes: Vec<Plane> = samples.iter().map(|s| fit_table(s, cfg)).collect();
    let above: Vec<Vec<Point3<f64>>> = voxels
        .iter()
        .zip(&table_planes)
        .map(|(v, plane)| above_plane(v, plane, cfg.table_threshold))
        .collect();
    (table_planes, above)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_model_lines_its_four_edge_faces_with_outward_normals() {
        let cfg = FusionParams::default();
        let table = TableTopParams {
            centre: [0.1, -0.05],
            ..TableTopParams::default()
        };
        let faces = table_edge_model(&table, &cfg, 0.005);
        let half = [0.6, 0.4];
        for (p, n) in &faces {
            // On the face its normal names (corners are on two), pointing out of the slab.
            let axis = (0..2).find(|&a| n[a] != 0.0).expect("a horizontal normal");
            assert!(
                ((p[axis] - table.centre[axis]).abs() - half[axis]).abs() < 1e-12,
                "{p:?} {n:?}"
            );
            assert_eq!(n[axis], (p[axis] - table.centre[axis]).signum(), "{p:?} {n:?}");
            assert_eq!(n.norm(), 1.0);
            assert!(
                p.z < -2.0 * cfg.table_threshold && p.z > -table.thickness,
                "{p:?}"
            );
        }
        // Five heights (z = -0.0375 ... -0.0175) along the 4 m of edge, every 5 mm.
        assert_eq!(faces.len(), 5 * 2 * (241 + 161));
    }
}
