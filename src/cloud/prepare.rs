//! From points read off a file or a camera to an [`ObjectCloud`] the planner can use.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::filters::{centroid, crop_box, estimate_normals, remove_statistical_outliers, voxel_downsample};
use super::index::PointIndex;
use super::ObjectCloud;
use crate::geometry::Aabb;

/// Point-cloud preprocessing before planning.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CloudParams {
    /// Voxel edge of the downsampling, m.
    pub voxel: f64,
    /// Neighbours used for normal estimation.
    pub normal_neighbours: usize,
    /// Statistical outlier removal: neighbours each point's mean distance is taken over.
    pub outlier_neighbours: usize,
    /// Statistical outlier removal: a point is dropped when its mean neighbour distance exceeds
    /// the cloud's mean by this many standard deviations.
    pub outlier_std_ratio: f64,
}

/// The shipped values (`config/dagdiff.yaml`'s `cloud` section).
impl Default for CloudParams {
    fn default() -> Self {
        CloudParams {
            voxel: 0.005,
            normal_neighbours: 20,
            outlier_neighbours: 16,
            outlier_std_ratio: 2.0,
        }
    }
}

/// Crops (when a workspace is given), voxel-downsamples and gives every point an outward normal.
///
/// Points that come with normals are taken as clean surface samples (a mesh sample, a processed
/// scan): they keep their normals (nearest original point) and skip outlier removal, which on a
/// clean cloud removes exactly the sparse edge points of rims and handles where grasps are. Points
/// without normals are treated as raw sensor data: statistical outlier removal, then PCA normals
/// over `cfg.normal_neighbours`.
pub fn prepare_object_cloud(
    points: &[Point3<f64>],
    normals: Option<&[Vector3<f64>]>,
    frame_id: &str,
    cfg: &CloudParams,
    workspace: Option<&Aabb>,
) -> ObjectCloud {
    let cropped = match workspace {
        Some(ws) => crop_box(points, &ws.min_point(), &ws.max_point()),
        None => points.to_vec(),
    };
    let down = voxel_downsample(&cropped, cfg.voxel);
    let clean = normals.is_some_and(|n| n.len() == points.len());
    let kept = if !clean && down.len() > cfg.outlier_neighbours + 1 {
        remove_statistical_outliers(&down, cfg.outlier_neighbours, cfg.outlier_std_ratio)
    } else {
        down
    };
    let normals = match normals {
        // Normals given with the points are exact (a mesh sample, a scanner): keep them.
        Some(given) if given.len() == points.len() && !points.is_empty() => {
            let index = PointIndex::new(points);
            kept.iter().map(|p| given[index.nearest(p).0]).collect()
        }
        _ if kept.len() > cfg.normal_neighbours => estimate_normals(&kept, cfg.normal_neighbours),
        _ => Vec::new(),
    };
    let points = if normals.len() == kept.len() {
        kept
    } else {
        Vec::new()
    };
    // A clean surface sample weighs the surface by area; the voxel grid does not.
    let surface_centroid = (clean && !points.is_empty())
        .then(|| centroid(cropped.iter().copied()))
        .flatten();
    ObjectCloud {
        frame_id: frame_id.to_owned(),
        points,
        normals,
        surface_centroid,
    }
}
