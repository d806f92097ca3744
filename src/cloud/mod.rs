//! Point clouds: reading files and PointCloud2, filtering, normals, segmentation.
//!
//! `io` reads PLY, PCD and .npy files; `pointcloud2` decodes sensor_msgs/PointCloud2 in any
//! field layout; `index` answers nearest-neighbour queries; `filters` turns camera points into
//! an object cloud (crop, voxel grid, outliers, table plane, clusters, normals, sampling).

mod error;
pub mod filters;
pub mod fusion;
pub mod icp;
pub mod index;
pub mod io;
pub mod pointcloud2;
pub mod prepare;
mod scalar;
pub mod views;

pub use error::CloudError;

use nalgebra::{Point3, Vector3};

/// An object's cloud, ready for planning: metric points in one frame, each with a unit normal
/// pointing out of the object.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ObjectCloud {
    /// Frame the points are in (the world frame once fused).
    pub frame_id: String,
    /// The points, metres.
    pub points: Vec<Point3<f64>>,
    /// Outward unit normals, one per point.
    pub normals: Vec<Vector3<f64>>,
}

impl ObjectCloud {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }
    /// True when the cloud has no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
    /// Mean of the points (the object's centre of mass, for a uniform object seen all round).
    pub fn centroid(&self) -> Point3<f64> {
        let n = self.points.len().max(1) as f64;
        Point3::from(self.points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n)
    }
}
