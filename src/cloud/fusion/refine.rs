//! ICP refinement: every camera after the first matched against the first (its voxels near
//! the object, and the table's edge faces), starting from the table-plane alignment, and the
//! report of how each went.

use nalgebra::{Point3, Vector3};

use super::crop::CameraPoints;
use super::params::FusionParams;
use super::region::NearObject;
use super::table::{table_alignment, table_edge_model, table_edge_voxels};
use super::voxels::{thinned, voxel_key, VoxelMap};
use super::{per_camera, LOG_TARGET};
use crate::cell::CameraExtrinsics;
use crate::cloud::icp::{icp_from, pca_normal, IcpRejection, IcpResult, IcpTarget};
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
fn icp_source(
    voxels: &[Point3<f64>],
    edges: &[Point3<f64>],
    edges_anchored: bool,
    viewpoint: &Point3<f64>,
    reference_origin: &Point3<f64>,
    cfg: &FusionParams,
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

/// ICP's target: the reference camera's voxels near the object and on the table's edge faces
/// (their normals left to ICP), then with `table_top.anchor` the table's edge model with its
/// known normals.
fn icp_target(
    voxels: &[Point3<f64>],
    edges: &[Point3<f64>],
    cfg: &FusionParams,
) -> (Vec<Point3<f64>>, Vec<Option<Vector3<f64>>>) {
    let mut target: Vec<Point3<f64>> = voxels.iter().chain(edges).copied().collect();
    let mut known_normals: Vec<Option<Vector3<f64>>> = vec![None; target.len()];
    if cfg.table_top.anchor {
        for (p, n) in table_edge_model(&cfg.table_top, cfg, cfg.icp.source_voxel) {
            target.push(p);
            known_normals.push(Some(n));
        }
    }
    (target, known_normals)
}

/// Refines every camera after the first against the first by ICP, when `fusion.refine` and
/// there are two cameras or more. A correction ICP trusts moves the camera's pose, its voxels
/// and its table sample; otherwise the extrinsics stay as they are. One report per refined
/// camera.
pub(super) fn refine_cameras(
    captures: &[(&[Point3<f64>], &CameraExtrinsics)],
    cropped: &[CameraPoints],
    near: &mut NearObject,
    poses: &mut [Pose],
    cfg: &FusionParams,
    voxel: f64,
) -> Vec<IcpReport> {
    let mut reports = Vec::new();
    if !(cfg.refine && near.voxels.len() > 1) {
        return reports;
    }
    let reference_origin = Point3::from(poses[0].translation.vector);
    // The table's edge faces, which every camera on that side sees, tie down the slides
    // and the yaw that an object's own faces may leave free (a drum spins on its axis).
    let edges = per_camera(&(0..cropped.len()).collect::<Vec<_>>(), |&c| {
        table_edge_voxels(&cropped[c].low, &cropped[c].beyond, &near.planes[c], cfg, voxel)
    });
    let (target, known_normals) = icp_target(&near.voxels[0], &edges[0], cfg);
    let target = IcpTarget {
        points: &target,
        viewpoint: Some(reference_origin),
        known_normals: Some(&known_normals),
    };
    for camera in 1..near.voxels.len() {
        let viewpoint = Point3::from(poses[camera].translation.vector);
        let (source, source_normals) = icp_source(
            &near.voxels[camera],
            &edges[camera],
            cfg.table_top.anchor,
            &viewpoint,
            &reference_origin,
            cfg,
        );
        let guess = table_alignment(&near.planes[camera], &near.planes[0], &near.region);
        let result = icp_from(&source, Some(&source_normals), &target, &guess, &cfg.icp);
        let frame_id = captures[camera].1.frame_id.clone();
        let applied = result.accepted();
        if applied {
            let t = result.correction;
            for p in near.voxels[camera]
                .iter_mut()
                .chain(near.table_samples[camera].iter_mut())
            {
                *p = t * *p;
            }
            poses[camera] = t * poses[camera];
        }
        log_outcome(&frame_id, &result, applied);
        reports.push(IcpReport {
            frame_id,
            result,
            applied,
            camera_pose: poses[camera],
        });
    }
    reports
}

/// Logs what became of one camera's ICP: the correction applied, the extrinsics fitting as
/// well, or ICP not trusted (a warning).
fn log_outcome(frame_id: &str, result: &IcpResult, applied: bool) {
    if applied {
        tracing::info!(
            target: LOG_TARGET,
            camera = %frame_id,
            fitness = result.fitness,
            rmse = result.rmse,
            constraint = result.constraint,
            cost = result.cost,
            extrinsics_cost = result.extrinsics_cost,
            moved = result.moved,
            translation = result.correction.translation.vector.norm(),
            rotation_deg = result.correction.rotation.angle().to_degrees(),
            "ICP correction applied"
        );
    } else if result
        .rejection
        .as_ref()
        .is_some_and(IcpRejection::extrinsics_fit_as_well)
    {
        tracing::info!(
            target: LOG_TARGET,
            camera = %frame_id,
            cost = result.cost,
            extrinsics_cost = result.extrinsics_cost,
            "ICP found no better fit than the extrinsics: using them as they are"
        );
    } else {
        tracing::warn!(
            target: LOG_TARGET,
            camera = %frame_id,
            reason = %result.rejection.as_ref().map(ToString::to_string).unwrap_or_default(),
            "ICP not trusted: using the extrinsics as they are"
        );
    }
}
