//! The first stage: each camera's points taken to the world frame by its extrinsics, cropped
//! to the workspace and split at the table band.

use nalgebra::Point3;

use super::params::{FusionSetup, TableTopParams};
use super::{per_camera, FusionError};
use crate::cell::CameraExtrinsics;
use crate::cloud::views::ViewBounds;
use crate::geometry::{Aabb, Pose};

/// One camera's workspace points in the world frame, split at the table band: the points
/// above it (the object, wherever it stands) and those below (mostly table).
pub(super) struct CameraPoints {
    pub(super) high: Vec<Point3<f64>>,
    pub(super) low: Vec<Point3<f64>>,
    /// Low points outside the workspace but near the table's edge faces (see [`edge_reach`]).
    pub(super) beyond: Vec<Point3<f64>>,
    /// The extent of all the camera's points (cropped or not) for its depth view, when one is
    /// built.
    pub(super) view_bounds: Option<ViewBounds>,
}

/// Where a camera's view of the table's edge faces can be, beyond the workspace: the table's
/// footprint and edge height grown by as far as a calibration error ICP could still correct
/// moves points (the first correspondence distance). The workspace may end at the table's
/// edge (it does in the shipped config), and a camera that is off by a centimetre would have
/// its edge faces cropped away.
fn edge_reach(table: &TableTopParams, band: f64, reach: f64) -> Aabb {
    let half = [0.5 * table.size[0] + reach, 0.5 * table.size[1] + reach];
    Aabb {
        min: [
            table.centre[0] - half[0],
            table.centre[1] - half[1],
            -table.thickness - reach,
        ],
        max: [table.centre[0] + half[0], table.centre[1] + half[1], band],
    }
}

/// Points inside the world box, after `pose` takes them from the camera frame to the world,
/// split at height `band` (and, with `edge_reach`, the low points outside the box within it);
/// with `view_bounds`, the extent of every point for the depth view too (this pass reads them
/// anyway).
fn to_world_cropped(
    points: &[Point3<f64>],
    pose: &Pose,
    workspace: &Aabb,
    band: f64,
    edge_reach: Option<Aabb>,
    view_bounds: bool,
) -> CameraPoints {
    let mut split = CameraPoints {
        high: Vec::new(),
        low: Vec::with_capacity(points.len()),
        beyond: Vec::new(),
        view_bounds: view_bounds.then(ViewBounds::default),
    };
    for p in points {
        if let Some(bounds) = &mut split.view_bounds {
            bounds.include(p);
        }
        let p = pose * p;
        if workspace.contains(&p) {
            if p.z > band {
                split.high.push(p);
            } else {
                split.low.push(p);
            }
        } else if edge_reach.is_some_and(|reach| reach.contains(&p)) {
            split.beyond.push(p);
        }
    }
    split
}

/// Every camera's points at `poses` (its extrinsics), cropped and split by [`to_world_cropped`],
/// one thread per camera; with ICP anchored on the table's edge faces, the low points near
/// them beyond the workspace too. Fails on the first camera with no point in the workspace.
pub(super) fn crop_cameras(
    captures: &[(&[Point3<f64>], &CameraExtrinsics)],
    poses: &[Pose],
    settings: &FusionSetup,
) -> Result<Vec<CameraPoints>, FusionError> {
    let cfg = &settings.fusion;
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
    Ok(cropped)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_points_beyond_the_workspace_are_kept_for_icp_alone() {
        let workspace = Aabb {
            min: [-0.6, -0.6, -0.05],
            max: [0.6, 0.6, 1.0],
        };
        let reach = edge_reach(&TableTopParams::default(), 0.04, 0.08);
        let points = [
            Point3::new(0.0, 0.0, 0.2),     // the object
            Point3::new(0.0, -0.4, -0.02),  // the -y edge face, inside the workspace
            Point3::new(-0.61, 0.0, -0.02), // the -x edge face seen 1 cm out
            Point3::new(-0.75, 0.0, -0.02), // beyond what ICP could pull in
            Point3::new(0.0, 0.0, -0.5),    // below the table
        ];
        let split = to_world_cropped(&points, &Pose::identity(), &workspace, 0.04, Some(reach), false);
        assert_eq!(split.high, vec![points[0]]);
        assert_eq!(split.low, vec![points[1]]);
        assert_eq!(split.beyond, vec![points[2]]);
        let without = to_world_cropped(&points, &Pose::identity(), &workspace, 0.04, None, false);
        assert!(without.beyond.is_empty());
    }
}
