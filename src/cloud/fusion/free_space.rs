//! The free-space views: every point a camera returned (table and background too, before any
//! grid) bounds the space it saw empty. Each camera's depth view is in its optical frame and
//! needs nothing but the camera's own points, so it is built on a thread of its own beside the
//! rest of fusion, on the core that its serial stages (table, merge, clustering) leave idle;
//! the ICP-refined pose places it afterwards.

use std::thread::{Scope, ScopedJoinHandle};
use std::time::{Duration, Instant};

use nalgebra::Point3;

use super::crop::CameraPoints;
use crate::cell::CameraExtrinsics;
use crate::cloud::views::{DepthView, FreeSpace, FreeSpaceParams, ViewBounds};
use crate::geometry::Pose;

/// The thread building the cameras' depth views: the views (at the identity pose) and the
/// time they took.
pub(super) type DepthViewsBuilding<'scope> = ScopedJoinHandle<'scope, (Vec<DepthView>, Duration)>;

/// Starts building each camera's depth view from all its points on a thread of `scope`, when
/// `free_space.check` is on.
pub(super) fn spawn_depth_views<'scope, 'a: 'scope>(
    scope: &'scope Scope<'scope, '_>,
    captures: &'a [(&'a [Point3<f64>], &'a CameraExtrinsics)],
    cropped: &'a [CameraPoints],
    free_space: &'a FreeSpaceParams,
) -> Option<DepthViewsBuilding<'scope>> {
    free_space.check.then(|| {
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
                        free_space.bin_angle,
                    )
                })
                .collect();
            (views, started.elapsed())
        })
    })
}

/// The cameras' free space: the built depth views, each placed at its camera's pose (after
/// the ICP correction); and the time the views took to build.
pub(super) fn placed_free_space(
    building: DepthViewsBuilding<'_>,
    poses: &[Pose],
    free_space: &FreeSpaceParams,
) -> (FreeSpace, Duration) {
    let (mut views, took) = building.join().expect("depth view thread");
    for (view, pose) in views.iter_mut().zip(poses) {
        view.set_pose(pose);
    }
    let free_space = FreeSpace::new(views, free_space.margin, free_space.travel_stop)
        .with_face_angle(Some(free_space.face_angle));
    (free_space, took)
}
