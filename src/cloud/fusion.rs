//! Fusing the cameras' clouds into one object cloud in the world frame (DESIGN.md's path):
//! to world by the extrinsics, crop to the workspace, voxel-downsample each camera, refine every
//! camera after the first against the first by ICP (falling back to the extrinsics, with a
//! warning, when ICP is not trusted), merge, remove the table plane, keep the object cluster,
//! estimate normals.
//!
//! Speed comes from working on downsampled clouds as early as possible: only the crop and the
//! first voxel grid see every camera point; ICP sees a sparser subset near the object; the
//! table RANSAC sees the low points only; normals are PCA on the object's points alone, oriented
//! towards the cameras that saw each point (a camera sees a surface from outside), which is
//! both faster and more reliable on a partial view than a propagated orientation.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use nalgebra::{Point3, Vector3};

use super::filters::{crop_box, euclidean_clusters, segment_plane, voxel_downsample};
use super::icp::{icp, pca_normal, IcpRejection, IcpResult};
use super::index::PointIndex;
use super::io::read_cloud;
use super::{CloudError, ObjectCloud};
use crate::calib::{CameraExtrinsics, Extrinsics};
use crate::config::{BoxConfig, CloudConfig, Config, FusionConfig};
use crate::geometry::Pose;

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

/// Everything fusion needs from the configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct FusionSettings {
    /// Frame of the fused cloud.
    pub world_frame: String,
    /// Points outside this world box are dropped first.
    pub workspace: BoxConfig,
    /// Voxel edge and normal neighbours.
    pub cloud: CloudConfig,
    /// ICP, table and clustering parameters.
    pub fusion: FusionConfig,
}

impl FusionSettings {
    /// The settings a configuration file gives.
    pub fn from_config(cfg: &Config) -> Self {
        FusionSettings {
            world_frame: cfg.world_frame.clone(),
            workspace: cfg.workspace,
            cloud: cfg.cloud,
            fusion: cfg.fusion,
        }
    }
}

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
    /// Time per stage.
    pub timings: StageTimings,
}

/// A multiply-xorshift hash for voxel keys: the default SipHash costs more than the rest of
/// the voxel grid together, and voxel keys need no protection from adversarial collisions.
#[derive(Default)]
struct VoxelHasher(u64);

impl Hasher for VoxelHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }
}

/// A plane `normal . p + offset = 0`: unit normal and offset.
type Plane = (Vector3<f64>, f64);

type VoxelMap<V> = HashMap<[i64; 3], V, BuildHasherDefault<VoxelHasher>>;

/// The merged voxel grid of several cameras' (downsampled) points: one centroid per voxel and
/// a bit mask of the cameras that put a point in it.
fn merge_voxels(clouds: &[&[Point3<f64>]], voxel: f64) -> (Vec<Point3<f64>>, Vec<u32>) {
    let capacity = clouds.iter().map(|c| c.len()).sum();
    let mut slot_of: VoxelMap<usize> = VoxelMap::with_capacity_and_hasher(capacity, Default::default());
    let mut sums: Vec<(Vector3<f64>, u32, u32)> = Vec::with_capacity(capacity);
    for (camera, cloud) in clouds.iter().enumerate() {
        let bit = 1u32 << camera.min(31);
        for p in *cloud {
            let key = [0, 1, 2].map(|i| (p[i] / voxel).floor() as i64);
            let slot = *slot_of.entry(key).or_insert_with(|| {
                sums.push((Vector3::zeros(), 0, 0));
                sums.len() - 1
            });
            let s = &mut sums[slot];
            s.0 += p.coords;
            s.1 += 1;
            s.2 |= bit;
        }
    }
    sums.into_iter()
        .map(|(sum, n, mask)| (Point3::from(sum / n as f64), mask))
        .unzip()
}

/// One point per voxel (the centroid), like `filters::voxel_downsample` but with the cheaper
/// hash: this grid sees every camera point.
fn fast_voxel_downsample(points: &[Point3<f64>], voxel: f64) -> Vec<Point3<f64>> {
    merge_voxels(&[points], voxel).0
}

/// Points inside the world box, after `pose` takes them from the camera frame to the world.
fn to_world_cropped(points: &[Point3<f64>], pose: &Pose, workspace: &BoxConfig) -> Vec<Point3<f64>> {
    let (min, max) = (workspace.min_point(), workspace.max_point());
    points
        .iter()
        .map(|p| pose * p)
        .filter(|p| (0..3).all(|i| p[i] >= min[i] && p[i] <= max[i]))
        .collect()
}

/// The xy box of the points higher than `band` above the table, grown by `margin`; `None`
/// when no point is that high.
fn object_region(points: &[Point3<f64>], band: f64, margin: f64) -> Option<(Point3<f64>, Point3<f64>)> {
    let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::INFINITY);
    let mut any = false;
    for p in points.iter().filter(|p| p.z > band) {
        any = true;
        lo.x = lo.x.min(p.x);
        lo.y = lo.y.min(p.y);
        hi.x = hi.x.max(p.x);
        hi.y = hi.y.max(p.y);
    }
    any.then(|| {
        (
            Point3::new(lo.x - margin, lo.y - margin, f64::NEG_INFINITY),
            Point3::new(hi.x + margin, hi.y + margin, f64::INFINITY),
        )
    })
}

/// The table plane of one camera's world points (RANSAC over the points lower than
/// `table_band`; the plane z = 0 when none tilted less than 20 deg is found) and the points
/// more than `table_threshold` above it.
fn remove_table(points: &[Point3<f64>], cfg: &FusionConfig) -> (Plane, Vec<Point3<f64>>) {
    let low: Vec<Point3<f64>> = points.iter().filter(|p| p.z < cfg.table_band).copied().collect();
    // RANSAC needs a few thousand points to find a plane this large; more only costs time.
    let stride = (low.len() / 3000).max(1);
    let sample: Vec<Point3<f64>> = low.iter().step_by(stride).copied().collect();
    let plane = segment_plane(&sample, cfg.table_threshold, cfg.table_iterations, 0)
        .filter(|plane| plane.normal.z > 20f64.to_radians().cos())
        .map_or((Vector3::z(), 0.0), |plane| (plane.normal, plane.offset));
    let above = points
        .iter()
        .filter(|p| plane.0.dot(&p.coords) + plane.1 > cfg.table_threshold)
        .copied()
        .collect();
    (plane, above)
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
    points
        .iter()
        .map(|p| {
            let near = index.knn(p, k);
            // No plane: a zero normal matches nothing, so the point sits ICP out.
            match pca_normal(near.iter().map(|&j| cloud[j])) {
                Some(n) if n.dot(&(viewpoint - p)) < 0.0 => -n,
                Some(n) => n,
                None => Vector3::zeros(),
            }
        })
        .collect()
}

/// Unit normals by PCA of each point's `k` nearest neighbours, each facing the cameras that
/// saw the point (`seen_by` bit masks over `camera_origins`). Points without a plane around
/// them get the direction towards their cameras.
fn camera_oriented_normals(
    points: &[Point3<f64>],
    seen_by: &[u32],
    camera_origins: &[Point3<f64>],
    k: usize,
) -> Vec<Vector3<f64>> {
    let index = PointIndex::new(points);
    let towards_cameras = |i: usize| -> Vector3<f64> {
        let p = points[i];
        camera_origins
            .iter()
            .enumerate()
            .filter(|(c, _)| seen_by[i] & (1 << (*c).min(31)) != 0)
            .fold(Vector3::zeros(), |s, (_, o)| s + (o - p).normalize())
    };
    let normal_of = |i: usize| -> Vector3<f64> {
        let view = towards_cameras(i);
        let near = index.knn(&points[i], k);
        match pca_normal(near.iter().map(|&j| points[j])) {
            Some(n) if n.dot(&view) < 0.0 => -n,
            Some(n) => n,
            None => view.try_normalize(1e-12).unwrap_or_else(Vector3::z),
        }
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(8);
    let chunk = points.len().div_ceil(threads).max(256);
    let mut normals = vec![Vector3::zeros(); points.len()];
    std::thread::scope(|scope| {
        for (c, out) in normals.chunks_mut(chunk).enumerate() {
            let normal_of = &normal_of;
            scope.spawn(move || {
                for (offset, n) in out.iter_mut().enumerate() {
                    *n = normal_of(c * chunk + offset);
                }
            });
        }
    });
    normals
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
    let cropped: Vec<Vec<Point3<f64>>> = std::thread::scope(|scope| {
        let handles: Vec<_> = captures
            .iter()
            .zip(&poses)
            .map(|((points, _), pose)| {
                scope.spawn(move || to_world_cropped(points, pose, &settings.workspace))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("crop thread"))
            .collect()
    });
    for ((points, extrinsics), kept) in captures.iter().zip(&cropped) {
        if kept.is_empty() {
            return Err(FusionError::EmptyAfterCrop {
                frame_id: extrinsics.frame_id.clone(),
                points: points.len(),
                min: settings.workspace.min,
                max: settings.workspace.max,
            });
        }
    }
    timings.to_world_crop = stage.elapsed();

    stage = Instant::now();
    let mut downsampled: Vec<Vec<Point3<f64>>> = std::thread::scope(|scope| {
        let handles: Vec<_> = cropped
            .iter()
            .map(|c| scope.spawn(move || fast_voxel_downsample(c, voxel)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("voxel thread"))
            .collect()
    });
    timings.downsample = stage.elapsed();

    stage = Instant::now();
    let mut reports = Vec::new();
    if cfg.refine && downsampled.len() > 1 {
        let region = object_region(&downsampled[0], cfg.table_band, cfg.icp_region_margin);
        let in_region = |points: &[Point3<f64>]| match &region {
            Some((lo, hi)) => crop_box(points, lo, hi),
            None => points.to_vec(),
        };
        let target = in_region(&downsampled[0]);
        let reference_origin = Point3::from(poses[0].translation.vector);
        for camera in 1..downsampled.len() {
            let nearby = in_region(&downsampled[camera]);
            let source = voxel_downsample(&nearby, cfg.icp.source_voxel);
            let viewpoint = Point3::from(poses[camera].translation.vector);
            let source_normals = normals_facing(&source, &nearby, cfg.icp.normal_neighbours, &viewpoint);
            let result = icp(
                &source,
                Some(&source_normals),
                &target,
                Some(reference_origin),
                &cfg.icp,
            );
            let frame_id = captures[camera].1.frame_id.clone();
            let applied = result.accepted();
            if applied {
                let t = result.correction;
                for p in &mut downsampled[camera] {
                    *p = t * *p;
                }
                poses[camera] = t * poses[camera];
                tracing::info!(
                    camera = %frame_id,
                    fitness = result.fitness,
                    rmse = result.rmse,
                    translation = result.correction.translation.vector.norm(),
                    rotation_deg = result.correction.rotation.angle().to_degrees(),
                    "ICP correction applied"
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
    let tables: Vec<(Plane, Vec<Point3<f64>>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = downsampled
            .iter()
            .map(|points| scope.spawn(move || remove_table(points, cfg)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("table thread"))
            .collect()
    });
    let table_planes: Vec<(Vector3<f64>, f64)> = tables.iter().map(|t| t.0).collect();
    timings.table = stage.elapsed();

    stage = Instant::now();
    let views: Vec<&[Point3<f64>]> = tables.iter().map(|t| t.1.as_slice()).collect();
    let (above_points, seen_by) = merge_voxels(&views, voxel);
    timings.merge = stage.elapsed();

    stage = Instant::now();
    let clusters = euclidean_clusters(&above_points, cfg.cluster_tolerance, cfg.min_cluster_points);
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
    let origins: Vec<Point3<f64>> = poses.iter().map(|p| Point3::from(p.translation.vector)).collect();
    let normals = camera_oriented_normals(&points, &seen, &origins, settings.cloud.normal_neighbours);
    timings.normals = stage.elapsed();
    timings.total = start.elapsed();

    Ok(FusionResult {
        cloud: ObjectCloud {
            frame_id: settings.world_frame.clone(),
            points,
            normals,
        },
        icp: reports,
        table_planes,
        cropped_points: cropped.iter().map(Vec::len).collect(),
        timings,
    })
}

/// Reads one cloud file per camera of `cfg.cameras` (in that order: camera1's file first; the
/// points in that camera's optical frame), looks each camera up in `extrinsics` by name, and
/// fuses them.
pub fn fuse_camera_files(
    files: &[PathBuf],
    extrinsics: &Extrinsics,
    cfg: &Config,
) -> Result<FusionResult, FusionError> {
    if files.len() > cfg.cameras.len() {
        return Err(FusionError::Cameras {
            detail: format!(
                "{} cloud files but the configuration names {} cameras",
                files.len(),
                cfg.cameras.len()
            ),
        });
    }
    let mut clouds = Vec::with_capacity(files.len());
    let mut cameras = Vec::with_capacity(files.len());
    for (file, camera) in files.iter().zip(&cfg.cameras) {
        let ext = extrinsics
            .cameras
            .get(&camera.name)
            .ok_or_else(|| FusionError::Cameras {
                detail: format!(
                    "{}: camera {:?} is not in the extrinsics file (it has {:?})",
                    file.display(),
                    camera.name,
                    extrinsics.cameras.keys().collect::<Vec<_>>()
                ),
            })?;
        clouds.push(read_cloud(Path::new(file))?.points);
        cameras.push(ext);
    }
    let captures: Vec<(&[Point3<f64>], &CameraExtrinsics)> = clouds
        .iter()
        .map(Vec::as_slice)
        .zip(cameras.iter().copied())
        .collect();
    fuse(&captures, &FusionSettings::from_config(cfg))
}

/// `fuse_camera_files` for the planner: the object cloud alone (the ICP outcome is logged).
pub fn fuse_camera_clouds(
    files: &[PathBuf],
    extrinsics: &Extrinsics,
    cfg: &Config,
) -> anyhow::Result<ObjectCloud> {
    Ok(fuse_camera_files(files, extrinsics, cfg)?.cloud)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merged_voxels_remember_their_cameras() {
        let a = vec![Point3::new(0.001, 0.001, 0.001), Point3::new(0.5, 0.5, 0.5)];
        let b = vec![Point3::new(0.003, 0.003, 0.003), Point3::new(-0.5, 0.0, 0.0)];
        let (points, masks) = merge_voxels(&[&a, &b], 0.01);
        assert_eq!(points.len(), 3);
        assert!((points[0] - Point3::new(0.002, 0.002, 0.002)).norm() < 1e-12);
        assert_eq!(masks, vec![0b11, 0b01, 0b10]);
    }

    #[test]
    fn fast_grid_matches_the_filters_grid() {
        let points: Vec<Point3<f64>> = (0..2000)
            .map(|i| {
                let t = i as f64 * 0.37;
                Point3::new(t.sin() * 0.3, t.cos() * 0.2, (t * 0.1).sin() * 0.1)
            })
            .collect();
        assert_eq!(
            fast_voxel_downsample(&points, 0.01),
            voxel_downsample(&points, 0.01)
        );
    }

    #[test]
    fn normals_face_the_camera_that_saw_them() {
        // A plane z = 0 seen from above by camera 0 and a plane x = 1 seen from +x by camera 1.
        let mut points = Vec::new();
        let mut seen = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                points.push(Point3::new(i as f64 * 0.01, j as f64 * 0.01, 0.0));
                seen.push(0b01);
                points.push(Point3::new(1.0, i as f64 * 0.01, j as f64 * 0.01));
                seen.push(0b10);
            }
        }
        let origins = [Point3::new(0.1, 0.1, 1.0), Point3::new(2.0, 0.1, 0.1)];
        let normals = camera_oriented_normals(&points, &seen, &origins, 8);
        for (i, n) in normals.iter().enumerate() {
            let expected = if seen[i] == 1 { Vector3::z() } else { Vector3::x() };
            assert!((n - expected).norm() < 1e-6, "point {i}: {n:?}");
        }
    }
}
