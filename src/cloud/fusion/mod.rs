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
//! object cluster and its normals). `voxels` is the grid they share, `params` the parameters, and `files` the entry
//! point that reads cloud files.

mod cluster;
mod crop;
mod files;
mod params;
mod refine;
mod region;
mod table;
mod voxels;

pub use files::fuse_camera_files;
pub use params::{ContactNormalConfig, FusionConfig, FusionSettings, TableTopConfig};
pub use refine::IcpReport;

use std::time::{Duration, Instant};

use nalgebra::{Point3, Vector3};

use super::views::{DepthView, FreeSpace, ViewBounds};
use super::{CloudError, ObjectCloud};
use crate::cell::CameraExtrinsics;
use crate::cloud::icp::{icp_from, IcpRejection, IcpTarget};
use crate::geometry::Pose;
use cluster::{camera_oriented_normals, grid_clusters, CellGrid};
use crop::{edge_reach, to_world_cropped};
use refine::icp_source;
use region::{object_region, object_voxels, REGION_CLEARANCE};
use table::{above_plane, fit_table, table_alignment, table_edge_model, table_edge_voxels, Plane};
use voxels::{merge_voxels, thinned};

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

/// Fuses camera clouds (points in each camera's optical frame, with its extrinsics) into one
/// object cloud in the world frame. The first capture is the reference; every other one is
/// refined against it by ICP when `settings.fusion.refine`.
pub fn fuse(
    captures: &[(&[Point3<f64>], &CameraExtrinsics)],
    settings: &FusionSettings,
) -> Result<FusionResult, FusionError> {
    let start = Instant::now();
    let mut timings = StageTimings::default();
    if captures.is_empty() {
        return Err(FusionError::NoCaptures);
    }
    let cfg = &settings.fusion;
    let voxel = settings.cloud.voxel;

    let mut stage = Instant::now();
    let mut poses: Vec<Pose> = captures.iter().map(|(_, e)| e.pose()).collect();
    let edge_reach = (cfg.refine && cfg.table_top.anchor && captures.len() > 1)
        .then(|| edge_reach(&cfg.table_top, cfg.table_band, cfg.icp.initial_max_distance));
    let jobs: Vec<(&[Point3<f64>], Pose)> = captures.iter().map(|c| c.0).zip(poses.iter().copied()).collect();
    let cropped = per_camera(&jobs, |(points, pose)| {
        to_world_cropped(
            points,
            pose,
            &settings.workspace,
            cfg.table_band,
            edge_reach,
            cfg.free_space.check,
        )
    });
    for ((points, extrinsics), kept) in captures.iter().zip(&cropped) {
        if kept.high.is_empty() && kept.low.is_empty() {
            return Err(FusionError::EmptyAfterCrop {
                frame_id: extrinsics.frame_id.clone(),
                points: points.len(),
                min: settings.workspace.min,
                max: settings.workspace.max,
            });
        }
    }
    timings.to_world_crop = stage.elapsed();

    std::thread::scope(|scope| {
        // Every point a camera returned (table and background too, before any grid) bounds
        // the space it saw empty. The grid is in the camera's optical frame and needs nothing
        // but the camera's own points, so it is built beside the rest of fusion, on the core
        // that its serial stages (table, merge, clustering) leave idle; the ICP-refined pose
        // places it afterwards.
        let depth_views = cfg.free_space.check.then(|| {
            let cropped = &cropped;
            scope.spawn(move || {
                let started = Instant::now();
                let views: Vec<DepthView> = captures
                    .iter()
                    .zip(cropped)
                    .map(|((points, ext), camera)| {
                        // The crop pass gathered the bounds, since the check is on.
                        let bounds = camera.view_bounds.unwrap_or_else(|| ViewBounds::of(points));
                        DepthView::from_bounded_points(
                            &ext.frame_id,
                            points,
                            &bounds,
                            &Pose::identity(),
                            cfg.free_space.bin_angle,
                        )
                    })
                    .collect();
                (views, started.elapsed())
            })
        });

        // Only the object's neighbourhood is gridded: the table elsewhere matters to the table
        // plane alone, which a thin sample of it gives.
        stage = Instant::now();
        let mut table_samples: Vec<Vec<Point3<f64>>> =
            cropped.iter().map(|c| thinned(&c.low, 3000)).collect();
        let planes: Vec<Plane> = table_samples.iter().map(|s| fit_table(s, cfg)).collect();
        let region = object_region(
            &cropped,
            &planes,
            REGION_CLEARANCE * cfg.table_threshold,
            cfg.icp_region_margin,
        );
        let mut voxels = per_camera(&cropped, |camera| object_voxels(camera, &region, voxel));
        timings.downsample = stage.elapsed();

        stage = Instant::now();
        let mut reports = Vec::new();
        if cfg.refine && voxels.len() > 1 {
            let reference_origin = Point3::from(poses[0].translation.vector);
            // The table's edge faces, which every camera on that side sees, tie down the slides
            // and the yaw that an object's own faces may leave free (a drum spins on its axis).
            let edges = per_camera(&(0..cropped.len()).collect::<Vec<_>>(), |&c| {
                table_edge_voxels(&cropped[c].low, &cropped[c].beyond, &planes[c], cfg, voxel)
            });
            let mut target: Vec<Point3<f64>> = voxels[0].iter().chain(&edges[0]).copied().collect();
            let mut known_normals: Vec<Option<Vector3<f64>>> = vec![None; target.len()];
            if cfg.table_top.anchor {
                for (p, n) in table_edge_model(&cfg.table_top, cfg, cfg.icp.source_voxel) {
                    target.push(p);
                    known_normals.push(Some(n));
                }
            }
            let target = IcpTarget {
                points: &target,
                viewpoint: Some(reference_origin),
                known_normals: Some(&known_normals),
            };
            for camera in 1..voxels.len() {
                let viewpoint = Point3::from(poses[camera].translation.vector);
                let (source, source_normals) = icp_source(
                    &voxels[camera],
                    &edges[camera],
                    cfg.table_top.anchor,
                    &viewpoint,
                    &reference_origin,
                    cfg,
                );
                let guess = table_alignment(&planes[camera], &planes[0], &region);
                let result = icp_from(&source, Some(&source_normals), &target, &guess, &cfg.icp);
                let frame_id = captures[camera].1.frame_id.clone();
                let applied = result.accepted();
                if applied {
                    let t = result.correction;
                    for p in voxels[camera].iter_mut().chain(table_samples[camera].iter_mut()) {
                        *p = t * *p;
                    }
                    poses[camera] = t * poses[camera];
                    tracing::info!(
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
                        camera = %frame_id,
                        cost = result.cost,
                        extrinsics_cost = result.extrinsics_cost,
                        "ICP found no better fit than the extrinsics: using them as they are"
                    );
                } else {
                    tracing::warn!(
                        camera = %frame_id,
                        reason = %result.rejection.as_ref().map(ToString::to_string).unwrap_or_default(),
                        "ICP not trusted: using the extrinsics as they are"
                    );
                }
                reports.push(IcpReport {
                    frame_id,
                    result,
                    applied,
                    camera_pose: poses[camera],
                });
            }
        }
        timings.icp = stage.elapsed();

        // Each camera's own table plane: a camera whose calibration ICP could not fix sees the
        // table tilted, and one shared plane would leave a wedge of its table behind.
        stage = Instant::now();
        let table_planes: Vec<Plane> = table_samples.iter().map(|s| fit_table(s, cfg)).collect();
        let above: Vec<Vec<Point3<f64>>> = voxels
            .iter()
            .zip(&table_planes)
            .map(|(v, plane)| above_plane(v, plane, cfg.table_threshold))
            .collect();
        timings.table = stage.elapsed();

        stage = Instant::now();
        let views: Vec<&[Point3<f64>]> = above.iter().map(Vec::as_slice).collect();
        let (above_points, seen_by) = merge_voxels(&views, voxel);
        timings.merge = stage.elapsed();

        stage = Instant::now();
        let clusters = grid_clusters(&above_points, cfg.cluster_tolerance, cfg.min_cluster_points);
        let Some(object) = clusters.first() else {
            return Err(FusionError::NoObject {
                remaining: above_points.len(),
                min_cluster_points: cfg.min_cluster_points,
            });
        };
        let points: Vec<Point3<f64>> = object.iter().map(|&i| above_points[i]).collect();
        let seen: Vec<u32> = object.iter().map(|&i| seen_by[i]).collect();
        timings.cluster = stage.elapsed();

        stage = Instant::now();
        let cell = cfg.normal_radius.max(voxel);
        let object_grid = CellGrid::new(&points, cell);
        let origins: Vec<Point3<f64>> = poses.iter().map(|p| Point3::from(p.translation.vector)).collect();
        let normals = camera_oriented_normals(&points, &object_grid, &seen, &origins, cfg.normal_radius);
        timings.normals = stage.elapsed();

        let free_space = depth_views.map(|building| {
            let (mut views, took) = building.join().expect("depth view thread");
            for (view, pose) in views.iter_mut().zip(&poses) {
                view.set_pose(pose);
            }
            timings.views = took;
            FreeSpace::new(views, cfg.free_space.margin, cfg.free_space.travel_stop)
                .with_face_angle(Some(cfg.free_space.face_angle))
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
            icp: reports,
            table_planes,
            cropped_points: cropped.iter().map(|c| c.high.len() + c.low.len()).collect(),
            free_space,
            timings,
        })
    })
}
