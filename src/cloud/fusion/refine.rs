//! ICP refinement: every camera after the first matched against the first (its voxels near
//! the object, and the table's edge faces), starting from the table-plane alignment, and the
//! report of how each went.

use nalgebra::{Point3, Vector3};

use super::params::FusionConfig;
use super::voxels::{thinned, voxel_key, VoxelMap};
use crate::cloud::icp::{pca_normal, IcpRejection, IcpResult};
use crate::cloud::index::PointIndex;
use crate::geometry::Pose;

/// How one camera's ICP refinement went.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpReport {
    /// The refined camera's frame.
    pub frame_id: String,
    /// What ICP found (`correction` is `world <- world`, applied on the left of the camera's
    /// extrinsics), its fitness, RMSE and the gate that failed, if any.
    pub result: IcpResult,
    /// True when the correction was applied; false when the extrinsics were used as they are.
    pub applied: bool,
    /// The camera pose the fused cloud used: `correction * extrinsics` when applied.
    pub camera_pose: Pose,
}

impl IcpReport {
    /// Why the correction was not applied (`None` when it was).
    pub fn rejection(&self) -> Option<&IcpRejection> {
        self.result.rejection.as_ref()
    }
}

/// PCA normals of `points` from their `k` nearest neighbours in `cloud`, facing `viewpoint`
/// (the camera that saw them).
fn normals_facing(
    points: &[Point3<f64>],
    cloud: &[Point3<f64>],
    k: usize,
    viewpoint: &Point3<f64>,
) -> Vec<Vector3<f64>> {
    let index = PointIndex::new(cloud);
    crate::parallel::map(points, crate::parallel::threads(), |p| {
        let near = index.knn(p, k);
        // No plane: a zero normal matches nothing, so the point sits ICP out.
        match pca_normal(near.iter().map(|&j| cloud[j])) {
            Some(n) if n.dot(&(viewpoint - p)) < 0.0 => -n,
            Some(n) => n,
            None => Vector3::zeros(),
        }
    })
}

/// The ICP source of one camera, from its voxels near the object and on the table's edge
/// faces: one voxel per `source_voxel` cell (a real voxel centroid, not an average over the
/// coarser cell, which would sit inside corners), at most `max_points` of them, with normals
/// facing the camera. Only the points the reference camera could see too (normal within 75 deg
/// of the direction to it) are kept, so the parts the reference never saw do not pull the fit.
/// With `edges_anchored` the table's model stands in for the reference on its edge faces: the
/// edge voxels are kept whichever way they face, at the full grid rather than one per
/// `source_voxel` cell (the faces are a few centimetres tall, and what they fix, the slides
/// along them and the yaw, nothing else in the view may), up to a third of `max_points` more.
pub(super) fn icp_source(
    voxels: &[Point3<f64>],
    edges: &[Point3<f64>],
    edges_anchored: bool,
    viewpoint: &Point3<f64>,
    reference_origin: &Point3<f64>,
    cfg: &FusionConfig,
) -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
    let all: Vec<Point3<f64>> = voxels.iter().chain(edges).copied().collect();
    let pooled = if edges_anchored { voxels } else { &all[..] };
    let mut first_in_cell: VoxelMap<()> = VoxelMap::default();
    let coarse: Vec<Point3<f64>> = pooled
        .iter()
        .filter(|p| {
            first_in_cell
                .insert(voxel_key(p, cfg.icp.source_voxel), ())
                .is_none()
        })
        .copied()
        .collect();
    let mut candidates = thinned(&coarse, cfg.icp_max_points);
    let object_points = candidates.len();
    if edges_anchored {
        // At full resolution a camera sees a thousand or more edge voxels; a third of the
        // object's budget, evenly along the faces, fixes the slides as well for less matching.
        candidates.extend(thinned(edges, cfg.icp_max_points / 3));
    }
    let normals = normals_facing(&candidates, &all, cfg.icp.normal_neighbours, viewpoint);
    let min_cos = 75f64.to_radians().cos();
    candidates
        .into_iter()
        .zip(normals)
        .enumerate()
        .filter(|(i, (p, n))| {
            *i >= object_points || n.dot(&(reference_origin - p)) > min_cos * (reference_origin - p).norm()
        })
        .map(|(_, pn)| pn)
        .unzip()
}
