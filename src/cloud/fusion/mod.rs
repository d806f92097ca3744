//! Fusing the cameras' clouds into one object cloud in the world frame (docs/design.md's path):
//! to world by the extrinsics, crop to the workspace, voxel-downsample each camera near the
//! object, refine every camera after the first against the first by ICP (starting from the
//! table-plane alignment, with the table top and its edge faces in the overlap; falling back to
//! the extrinsics, with a warning, when ICP is not trusted), remove each camera's table plane,
//! merge, keep the object cluster, estimate normals.
//!
//! Speed comes from working on downsampled clouds as early as possible: only the crop sees
//! every camera point; the voxel grid sees the points above the table and the table near the
//! object; the table RANSAC sees a thin sample of the low points; ICP sees at most
//! `fusion.icp_max_points` camera2 points; clustering and normals use a hash grid over the
//! object's voxels. Normals are PCA within `fusion.normal_radius`, oriented towards the cameras
//! that saw each point (a camera sees a surface from outside), which is both faster and more
//! reliable on a partial view than a propagated orientation.
//!
//! One stage a module, in the order [`fuse`] runs them: `crop` (to world and crop), `region`
//! (where the object stands, and each camera's grid near it), `refine` (ICP and its report),
//! `table` (the table planes and the table top's edge faces that anchor ICP), `cluster` (the
//! object cluster and its normals), and `free_space` (the depth views, built beside the
//! others). `voxels` is the grid they share, `params` the parameters, and `files` the entry
//! point that reads cloud files.

mod cluster;
mod crop;
mod files;
mod free_space;
mod params;
mod refine;
mod region;
mod table;
mod voxels;

pub use files::fuse_camera_files;
pub use params::{ContactNormalParams, FusionParams, FusionSetup, TableTopParams};
pub use refine::IcpReport;

use std::time::{Duration, Instant};

use nalgebra::{Point3, Vector3};

use super::{CloudError, ObjectCloud};
use crate::cell::CameraExtrinsics;
use crate::cloud::views::FreeSpace;
use crate::geometry::Pose;
use cluster::{object_cluster, object_normals};
use crop::crop_cameras;
use free_space::{placed_free_space, spawn_depth_views};
use refine::refine_cameras;
use region::NearObject;
use table::remove_tables;
use voxels::merge_voxels;

/// The target of fusion's log lines, whichever of its modules writes them.
const LOG_TARGET: &str = module_path!();

/// What went wrong fusing clouds.
#[derive(Debug, thiserror::Error)]
pub enum FusionError {
    /// `fuse` was given no capture.
    #[error("no camera cloud to fuse: expected at least one")]
    NoCaptures,
    /// A camera's cloud has no point inside the workspace box.
    #[error("camera {frame_id:?}: none of its {points} points lies in the workspace {min:?}..{max:?} after its extrinsics")]
    EmptyAfterCrop {
        /// The camera's frame.
        frame_id: String,
        /// Points it had.
        points: usize,
        /// Workspace minimum corner.
        min: [f64; 3],
        /// Workspace maximum corner.
        max: [f64; 3],
    },
    /// Nothing but the table (and specks smaller than `min_cluster_points`) was seen.
    #[error("no object above the table: {remaining} points left after table removal, none in a cluster of at least {min_cluster_points}")]
    NoObject {
        /// Points left after removing the table.
        remaining: usize,
        /// The clustering gate.
        min_cluster_points: usize,
    },
    /// A cloud file could not be read.
    #[error(transparent)]
    Cloud(#[from] CloudError),
    /// The clouds and the cameras do not pair up.
    #[error("{detail}")]
    Cameras {
        /// Which camera or file is missing.
        detail: String,
    },
}

/// Wall time of each fusion stage.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageTimings {
    /// Transforming every camera point to the world frame and cropping to the workspace.
    pub to_world_crop: Duration,
    /// The per-camera voxel grid.
    pub downsample: Duration,
    /// Choosing the ICP points and running ICP.
    pub icp: Duration,
    /// Merging the cameras into one voxel grid.
    pub merge: Duration,
    /// Table-plane RANSAC and removal.
    pub table: Duration,
    /// Euclidean clustering.
    pub cluster: Duration,
    /// Normal estimation and orientation.
    pub normals: Duration,
    /// The cameras' depth views (free space), built on a thread of their own beside the
    /// stages from the downsampling on: not part of `total` unless the other stages finish
    /// first.
    pub views: Duration,
    /// The whole of `fuse`.
    pub total: Duration,
}

/// The fused object and how it was made.
#[derive(Debug, Clone, PartialEq)]
pub struct FusionResult {
    /// The object's points and outward normals in the world frame.
    pub cloud: ObjectCloud,
    /// One report per camera after the first (each refined against the first).
    pub icp: Vec<IcpReport>,
    /// The table plane removed from each camera's points, as `(unit normal, offset)` with
    /// `normal . p + offset = 0` (world frame, after the ICP correction).
    pub table_planes: Vec<(Vector3<f64>, f64)>,
    /// Points per camera inside the workspace, before downsampling.
    pub cropped_points: Vec<usize>,
    /// What the cameras saw: each camera's depth view (from all its points, at its pose after
    /// the ICP correction), for the free-space check of grasps planned on this cloud; `None`
    /// when `fusion.free_space.check` is off.
    pub free_space: Option<FreeSpace>,
    /// Time per stage.
    pub timings: StageTimings,
}

/// Runs `work` on every item, one scoped thread each, and collects the results in order.
fn per_camera<T: Sync, R: Send>(items: &[T], work: impl Fn(&T) -> R + Sync) -> Vec<R> {
    std::thread::scope(|scope| {
        let work = &work;
        let handles: Vec<_> = items.iter().map(|item| scope.spawn(move || work(item))).collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("fusion worker thread"))
            .collect()
    })
}

/// Runs one stage of [`fuse`], recording its wall time in `took`.
fn timed<R>(took: &mut Duration, stage: impl FnOnce() -> R) -> R {
    let started = Instant::now();
    let result = stage();
    *took = started.elapsed();
    result
}

/// Fuses camera clouds (points in each camera's optical frame, with its extrinsics) into one
/// object cloud in the world frame. The first capture is the reference; every other one is
/// refined against it by ICP when `settings.fusion.refine`.
pub fn fuse(
    captures: &[(&[Point3<f64>], &CameraExtrinsics)],
    settings: &FusionSetup,
) -> Result<FusionResult, FusionError> {
    let start = Instant::now();
    let mut timings = StageTimings::default();
    if captures.is_empty() {
        return Err(FusionError::NoCaptures);
    }
    let cfg = &settings.fusion;
    let voxel = settings.cloud.voxel;

    let mut poses: Vec<Pose> = captures.iter().map(|(_, e)| e.pose()).collect();
    let cropped = timed(&mut timings.to_world_crop, || {
        crop_cameras(captures, &poses, settings)
    })?;

    std::thread::scope(|scope| {
        let depth_views = spawn_depth_views(scope, captures, &cropped, &cfg.free_space);
        let mut near = timed(&mut timings.downsample, || NearObject::grid(&cropped, cfg, voxel));
        let icp = timed(&mut timings.icp, || {
            refine_cameras(captures, &cropped, &mut near, &mut poses, cfg, voxel)
        });
        let (table_planes, above) = timed(&mut timings.table, || {
            remove_tables(&near.table_samples, &near.voxels, cfg)
        });
        let (above_points, seen_by) = timed(&mut timings.merge, || {
            let views: Vec<&[Point3<f64>]> = above.iter().map(Vec::as_slice).collect();
            merge_voxels(&views, voxel)
        });
        let (points, seen) = timed(&mut timings.cluster, || {
            object_cluster(&above_points, &seen_by, cfg)
        })?;
        let normals = timed(&mut timings.normals, || {
            object_normals(&points, &seen, &poses, cfg, voxel)
        });
        let free_space = depth_views.map(|building| {
            let (free_space, took) = placed_free_space(building, &poses, &cfg.free_space);
            timings.views = took;
            free_space
        });
        timings.total = start.elapsed();

        Ok(FusionResult {
            cloud: ObjectCloud {
                frame_id: settings.world_frame.clone(),
                points,
                normals,
                // A partial view: gravity is estimated from what was seen (`observed_centre`).
                surface_centroid: None,
            },
            icp,
            table_planes,
            cropped_points: cropped.iter().map(|c| c.high.len() + c.low.len()).collect(),
            free_space,
            timings,
        })
    })
}
