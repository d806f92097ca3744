//! Point clouds: reading files, filtering, normals, segmentation (sensor_msgs/PointCloud2 is
//! `ros::pointcloud2`'s).
//!
//! `io` reads PLY, PCD and .npy files; `index` answers nearest-neighbour queries; `filters` turns camera points into
//! an object cloud (crop, voxel grid, outliers, table plane, clusters, normals, sampling).

mod error;
pub mod filters;
pub mod fusion;
pub mod icp;
pub mod index;
pub mod io;
pub mod prepare;
pub(crate) mod scalar;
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
    /// The mean of the clean surface sample the points were thinned from, when they came as one
    /// (a mesh sample, a processed scan: points given with normals): the centre of gravity of
    /// a uniform shell. The voxel grid keeps one point per voxel whatever the surface in it,
    /// so the kept points' mean weighs thin parts, whose two faces share voxels, at about half
    /// their area (7.4-7.9 mm off the surface centroid on the library's frying pans). `None`
    /// for sensor data, whose density follows the camera rather than the surface.
    pub surface_centroid: Option<Point3<f64>>,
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
    /// Mean of the points (the model's normalisation centre, docs/model-contract.md).
    pub fn centroid(&self) -> Point3<f64> {
        filters::centroid(self.points.iter().copied()).unwrap_or_else(Point3::origin)
    }
    /// Where gravity acts on an object seen all round: the surface sample's centroid when the
    /// cloud was thinned from one, else the points' mean.
    pub fn centre_of_gravity(&self) -> Point3<f64> {
        self.surface_centroid.unwrap_or_else(|| self.centroid())
    }
}
