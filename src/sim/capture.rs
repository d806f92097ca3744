//! Simulated RealSense D455 depth captures of a mesh standing on a table.
//!
//! A capture ray-casts the depth stream's pixel grid (848 x 480 over 87 x 58 degrees, optionally
//! decimated) against the mesh and the table top (the plane z = 0 over a finite rectangle, with
//! its edge faces),
//! then degrades the depth the way an active stereo camera does: Gaussian noise along the ray
//! whose RMS grows with z^2 (stereo disparity error), dropouts where the ray grazes the surface
//! and at depth discontinuities (where stereo matching fails), and a few random dropouts. Every
//! random choice comes from one seeded ChaCha8 stream, so a capture is reproducible.
//!
//! Points come out in the camera's optical frame (x right, y down, z forward), as the
//! realsense2_camera driver publishes them; `perturb_extrinsics` makes a wrong calibration to
//! exercise ICP.

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use parry3d::math::Vector as GlamVector;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::TriMesh;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::cell::{CameraExtrinsics, Extrinsics};
use crate::cloud::io::write_ply;
use crate::cloud::CloudError;
use crate::geometry::{quat_xyzw, so3_exp, Pose};
use crate::mesh::Mesh;

/// What went wrong simulating or writing a capture.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// A capture parameter is out of its range.
    #[error("capture parameter `{field}`: expected {expected}, got {got}")]
    InvalidParameter {
        /// The `CaptureParams` field.
        field: &'static str,
        /// What it must be.
        expected: &'static str,
        /// Its value.
        got: String,
    },
    /// The mesh cannot be ray-cast (no triangle, or a vertex index past the vertices).
    #[error("mesh with {vertices} vertices and {triangles} triangles cannot be ray-cast: {detail}")]
    InvalidMesh {
        /// Number of vertices.
        vertices: usize,
        /// Number of triangles.
        triangles: usize,
        /// What is wrong.
        detail: String,
    },
    /// Writing a cloud failed.
    #[error(transparent)]
    Cloud(#[from] CloudError),
    /// Writing the extrinsics file failed.
    #[error("{path}: cannot write extrinsics: {detail}")]
    Extrinsics {
        /// The file.
        path: PathBuf,
        /// The operating system's or serialiser's error.
        detail: String,
    },
}

/// The finite table top the object stands on: the plane z = 0 over an axis-aligned rectangle,
/// the top of a slab whose four vertical edge faces reach `thickness` below it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableTop {
    /// Centre of the rectangle in the world xy plane, m.
    pub centre: [f64; 2],
    /// Its extent along world x and y, m.
    pub size: [f64; 2],
    /// Depth of the table top's edge faces below z = 0, m (0: a top without edges).
    pub thickness: f64,
}

impl Default for TableTop {
    /// The cell's table as the configuration's default describes it (`fusion.table_top`: 1.2 m
    /// along x by 0.8 m along y, centred on the world origin, a 4 cm thick top), so that the
    /// simulated table is the one fusion's ICP anchors on.
    fn default() -> Self {
        TableTop::from(&crate::cloud::fusion::TableTopParams::default())
    }
}

impl From<&crate::cloud::fusion::TableTopParams> for TableTop {
    fn from(table: &crate::cloud::fusion::TableTopParams) -> Self {
        TableTop {
            centre: table.centre,
            size: table.size,
            thickness: table.thickness,
        }
    }
}

impl TableTop {
    /// The nearest hit of the ray `origin + s * ray` (s in `(0, max_depth]`) on the top or an
    /// edge face: the ray parameter and the cosine between ray and face normal.
    fn cast(&self, origin: &Point3<f64>, ray: &Vector3<f64>, max_depth: f64) -> Option<(f64, f64)> {
        let length = ray.norm();
        let half = [0.5 * self.size[0], 0.5 * self.size[1]];
        let centre = [self.centre[0], self.centre[1]];
        let mut best: Option<(f64, f64)> = None;
        let mut consider = |s: f64, cos: f64| {
            if s > 0.0 && s <= max_depth && best.is_none_or(|(b, _)| s < b) {
                best = Some((s, cos));
            }
        };
        // The top, seen from above.
        if ray.z < 0.0 && origin.z > 0.0 {
            let s = -origin.z / ray.z;
            let hit = origin + ray * s;
            if (hit.x - centre[0]).abs() <= half[0] && (hit.y - centre[1]).abs() <= half[1] {
                consider(s, -ray.z / length);
            }
        }
        // Each edge face, seen from outside the slab.
        if self.thickness > 0.0 {
            for axis in 0..2 {
                let other = 1 - axis;
                for side in [-1.0, 1.0] {
                    let plane = centre[axis] + side * half[axis];
                    if ray[axis] * side >= 0.0 || (origin[axis] - plane) * side <= 0.0 {
                        continue;
                    }
                    let s = (plane - origin[axis]) / ray[axis];
                    let hit = origin + ray * s;
                    if (hit[other] - centre[other]).abs() <= half[other]
                        && hit.z <= 0.0
                        && hit.z >= -self.thickness
                    {
                        consider(s, (ray[axis] * side).abs() / length);
                    }
                }
            }
        }
        best
    }
}

/// How a capture is simulated. The defaults model a D455's depth stream at 848 x 480.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaptureParams {
    /// Full-resolution image width, pixels. Default 848.
    pub width: u32,
    /// Full-resolution image height, pixels. Default 480.
    pub height: u32,
    /// Horizontal field of view, degrees. Default 87 (D455 depth).
    pub horizontal_fov_deg: f64,
    /// Vertical field of view, degrees. Default 58 (D455 depth).
    pub vertical_fov_deg: f64,
    /// Keep one pixel in `decimation` along each image axis (the driver's decimation filter).
    /// Default 1 (no decimation).
    pub decimation: u32,
    /// Nearest valid depth, m. Default 0.4.
    pub min_depth: f64,
    /// Farthest valid depth, m. Default 6.0 (the D455's ideal range ends there).
    pub max_depth: f64,
    /// Stereo baseline, m. Default 0.095 (D455).
    pub baseline: f64,
    /// RMS disparity error, pixels at full resolution. Depth RMS is
    /// `z^2 * subpixel_rms / (fx * baseline)`: with the default 0.08 it is 2.3 mm at 1.1 m and
    /// 30 mm (0.75 %) at 4 m, within the D455's "under 2 % at 4 m".
    pub subpixel_rms: f64,
    /// Angle between the ray and the surface normal above which pixels start to drop out,
    /// degrees. Default 70.
    pub grazing_start_deg: f64,
    /// Angle at which every pixel drops out; the dropout probability rises linearly from
    /// `grazing_start_deg`. Default 85.
    pub grazing_limit_deg: f64,
    /// A pixel whose depth differs from a neighbour's by more than this (or whose neighbour has
    /// no depth) is on a depth edge and drops out, m. Default 0.02.
    pub edge_jump: f64,
    /// Pixels (of the decimated image) around a depth edge that drop out. Default 1.
    pub edge_band_px: u32,
    /// Probability that any other pixel drops out. Default 0.005.
    pub random_dropout: f64,
    /// The table top, or `None` for an object floating in empty space. Default `TableTop::default()`.
    pub table: Option<TableTop>,
    /// Height of the table top above the floor, m: the floor is the plane z = -floor, without
    /// bounds, seen from above. Default 0.75 (a workbench). A real camera sees the floor past the
    /// table's edges; without it those pixels return nothing, and the space they cross stays
    /// unknown to the free-space check (`cloud::views`). `None`: nothing below the table.
    pub floor: Option<f64>,
}

impl Default for CaptureParams {
    fn default() -> Self {
        CaptureParams {
            width: 848,
            height: 480,
            horizontal_fov_deg: 87.0,
            vertical_fov_deg: 58.0,
            decimation: 1,
            min_depth: 0.4,
            max_depth: 6.0,
            baseline: 0.095,
            subpixel_rms: 0.08,
            grazing_start_deg: 70.0,
            grazing_limit_deg: 85.0,
            edge_jump: 0.02,
            edge_band_px: 1,
            random_dropout: 0.005,
            table: Some(TableTop::default()),
            floor: Some(0.75),
        }
    }
}

/// Pinhole intrinsics of a depth image (pixel centres at integer + 0.5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthIntrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

impl DepthIntrinsics {
    /// The full-resolution intrinsics of `cfg` (principal point at the image centre).
    pub fn full_resolution(cfg: &CaptureParams) -> Self {
        let (w, h) = (cfg.width as f64, cfg.height as f64);
        DepthIntrinsics {
            width: cfg.width,
            height: cfg.height,
            fx: 0.5 * w / (0.5 * cfg.horizontal_fov_deg).to_radians().tan(),
            fy: 0.5 * h / (0.5 * cfg.vertical_fov_deg).to_radians().tan(),
            cx: 0.5 * w,
            cy: 0.5 * h,
        }
    }

    /// The intrinsics after keeping one pixel in `factor` along each axis.
    pub fn decimated(&self, factor: u32) -> Self {
        let f = factor.max(1) as f64;
        DepthIntrinsics {
            width: self.width / factor.max(1),
            height: self.height / factor.max(1),
            fx: self.fx / f,
            fy: self.fy / f,
            cx: self.cx / f,
            cy: self.cy / f,
        }
    }

    /// The ray through pixel `(u, v)`'s centre in the optical frame, scaled to z = 1 (so a
    /// depth z gives the point `ray * z`).
    pub fn ray(&self, u: u32, v: u32) -> Vector3<f64> {
        Vector3::new(
            (u as f64 + 0.5 - self.cx) / self.fx,
            (v as f64 + 0.5 - self.cy) / self.fy,
            1.0,
        )
    }
}

/// One simulated depth capture.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthCapture {
    /// Intrinsics of the (decimated) image the points come from.
    pub intrinsics: DepthIntrinsics,
    /// The valid points, row by row, in the camera's optical frame, m.
    pub points: Vec<Point3<f64>>,
}

impl DepthCapture {
    /// Writes the points (optical frame) as a binary PLY file.
    pub fn write_ply(&self, path: &Path) -> Result<(), CloudError> {
        write_ply(path, &self.points, None, true)
    }
}

/// Every capture parameter within its range; the first that is not, as an error.
fn check(cfg: &CaptureParams) -> Result<(), CaptureError> {
    check_image(cfg)?;
    check_depth(cfg)?;
    check_dropouts(cfg)?;
    check_surroundings(cfg)
}

/// An out-of-range capture parameter.
fn bad(field: &'static str, expected: &'static str, got: String) -> Result<(), CaptureError> {
    Err(CaptureError::InvalidParameter { field, expected, got })
}

/// The image: its size, fields of view and decimation.
fn check_image(cfg: &CaptureParams) -> Result<(), CaptureError> {
    if cfg.width == 0 || cfg.height == 0 {
        return bad(
            "width/height",
            "at least one pixel each",
            format!("{} x {}", cfg.width, cfg.height),
        );
    }
    for (field, fov) in [
        ("horizontal_fov_deg", cfg.horizontal_fov_deg),
        ("vertical_fov_deg", cfg.vertical_fov_deg),
    ] {
        if !(fov > 0.0 && fov < 180.0) {
            return bad(field, "an angle in (0, 180) degrees", fov.to_string());
        }
    }
    if cfg.decimation == 0 || cfg.decimation > cfg.width.min(cfg.height) {
        return bad(
            "decimation",
            "a factor >= 1 no larger than the image",
            cfg.decimation.to_string(),
        );
    }
    Ok(())
}

/// The depth range and the stereo noise model.
fn check_depth(cfg: &CaptureParams) -> Result<(), CaptureError> {
    if !(cfg.min_depth >= 0.0 && cfg.max_depth > cfg.min_depth && cfg.max_depth.is_finite()) {
        return bad(
            "min_depth/max_depth",
            "0 <= min_depth < max_depth, finite",
            format!("{} / {}", cfg.min_depth, cfg.max_depth),
        );
    }
    if !(cfg.baseline > 0.0 && cfg.baseline.is_finite()) {
        return bad("baseline", "a length > 0 in metres", cfg.baseline.to_string());
    }
    if !(cfg.subpixel_rms >= 0.0 && cfg.subpixel_rms.is_finite()) {
        return bad(
            "subpixel_rms",
            "a disparity error >= 0 in pixels",
            cfg.subpixel_rms.to_string(),
        );
    }
    Ok(())
}

/// The dropouts: grazing angles, depth edges and random ones.
fn check_dropouts(cfg: &CaptureParams) -> Result<(), CaptureError> {
    if !(0.0 <= cfg.grazing_start_deg
        && cfg.grazing_start_deg < cfg.grazing_limit_deg
        && cfg.grazing_limit_deg <= 90.0)
    {
        return bad(
            "grazing_start_deg/grazing_limit_deg",
            "0 <= start < limit <= 90 degrees",
            format!("{} / {}", cfg.grazing_start_deg, cfg.grazing_limit_deg),
        );
    }
    if cfg.edge_jump.is_nan() || cfg.edge_jump <= 0.0 {
        return bad(
            "edge_jump",
            "a depth step > 0 in metres",
            cfg.edge_jump.to_string(),
        );
    }
    if !(0.0..=1.0).contains(&cfg.random_dropout) {
        return bad(
            "random_dropout",
            "a probability in [0, 1]",
            cfg.random_dropout.to_string(),
        );
    }
    Ok(())
}

/// The floor and the table top around the object.
fn check_surroundings(cfg: &CaptureParams) -> Result<(), CaptureError> {
    if let Some(f) = cfg.floor {
        if !(f > 0.0 && f.is_finite()) {
            return bad("floor", "a finite height > 0 below the table top", f.to_string());
        }
    }
    if let Some(t) = cfg.table {
        if !(t.size[0] > 0.0
            && t.size[1] > 0.0
            && t.centre.iter().all(|c| c.is_finite())
            && t.thickness >= 0.0
            && t.thickness.is_finite())
        {
            return bad(
                "table",
                "a finite centre, a positive size and a finite thickness >= 0",
                format!("{t:?}"),
            );
        }
    }
    Ok(())
}

/// A mesh prepared for ray casting (parry3d's BVH over its triangles, in f32 world
/// coordinates). Build it once to capture the same mesh from several cameras.
pub struct CaptureScene {
    mesh: TriMesh,
}

impl std::fmt::Debug for CaptureScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CaptureScene")
            .field("triangles", &self.mesh.indices().len())
            .finish()
    }
}

impl CaptureScene {
    /// Builds the ray-casting structure of `mesh` (world frame, metres).
    pub fn new(mesh: &Mesh) -> Result<Self, CaptureError> {
        let invalid = |detail: String| CaptureError::InvalidMesh {
            vertices: mesh.vertices.len(),
            triangles: mesh.triangles.len(),
            detail,
        };
        if let Some(t) = mesh
            .triangles
            .iter()
            .find(|t| t.iter().any(|&i| i as usize >= mesh.vertices.len()))
        {
            return Err(invalid(format!("triangle {t:?} indexes past the vertices")));
        }
        let vertices = mesh
            .vertices
            .iter()
            .map(|p| GlamVector::new(p.x as f32, p.y as f32, p.z as f32))
            .collect();
        let trimesh = TriMesh::new(vertices, mesh.triangles.clone()).map_err(|e| invalid(e.to_string()))?;
        Ok(CaptureScene { mesh: trimesh })
    }

    /// Depth of the nearest surface (mesh, table or floor) along `ray_world` from `origin`, as
    /// the ray parameter (the ray has optical-frame z = 1, so the parameter is the z depth), with
    /// the cosine of the angle between ray and surface normal.
    fn cast(
        &self,
        origin: &Point3<f64>,
        ray_world: &Vector3<f64>,
        cfg: &CaptureParams,
    ) -> Option<(f64, f64)> {
        let (table, max_depth) = (cfg.table.as_ref(), cfg.max_depth);
        let ray = Ray::new(
            GlamVector::new(origin.x as f32, origin.y as f32, origin.z as f32),
            GlamVector::new(ray_world.x as f32, ray_world.y as f32, ray_world.z as f32),
        );
        let length = ray_world.norm();
        let mut best = self
            .mesh
            .cast_local_ray_and_get_normal(&ray, max_depth as f32, true)
            .map(|hit| {
                let n = Vector3::new(hit.normal.x as f64, hit.normal.y as f64, hit.normal.z as f64);
                let cos = (n.dot(ray_world) / (length * n.norm().max(f64::MIN_POSITIVE))).abs();
                (hit.time_of_impact as f64, cos)
            });
        let floor = cfg.floor.and_then(|h| {
            // Only from above: the floor's underside is never in view.
            let s = (-h - origin.z) / ray_world.z;
            (ray_world.z < 0.0 && origin.z > -h && s <= max_depth).then(|| (s, -ray_world.z / length))
        });
        for (depth, cos) in [table.and_then(|t| t.cast(origin, ray_world, max_depth)), floor]
            .into_iter()
            .flatten()
        {
            if best.is_none_or(|(d, _)| depth < d) {
                best = Some((depth, cos));
            }
        }
        best
    }
}

/// Simulates one depth capture of `scene` from a camera at `camera_pose` (`world <- optical
/// frame`), with its own seeded noise and dropouts.
pub fn capture(
    scene: &CaptureScene,
    camera_pose: &Pose,
    cfg: &CaptureParams,
    seed: u64,
) -> Result<DepthCapture, CaptureError> {
    check(cfg)?;
    let full = DepthIntrinsics::full_resolution(cfg);
    let k = full.decimated(cfg.decimation);
    let exact = ExactDepth::cast(scene, camera_pose, &k, cfg);
    let dropped_edge = exact.edge_band(&exact.depth_edges(cfg.edge_jump), cfg.edge_band_px as usize);
    let points = exact.measure(&dropped_edge, &k, full.fx, cfg, seed);
    Ok(DepthCapture {
        intrinsics: k,
        points,
    })
}

/// The exact depth of each pixel of an image, row by row, before the camera degrades it.
struct ExactDepth {
    width: usize,
    height: usize,
    /// Depth along the optical axis, m; NaN: no return.
    depth: Vec<f64>,
    /// Cosine between the pixel's ray and the surface normal where it hits.
    cosine: Vec<f64>,
}

impl ExactDepth {
    /// Casts every pixel's ray of `k` from the camera at `camera_pose`; returns nearer than
    /// the minimum depth count as none.
    fn cast(scene: &CaptureScene, camera_pose: &Pose, k: &DepthIntrinsics, cfg: &CaptureParams) -> Self {
        let (w, h) = (k.width as usize, k.height as usize);
        let origin = Point3::from(camera_pose.translation.vector);
        let rotation = camera_pose.rotation;
        let mut depth = vec![f64::NAN; w * h];
        let mut cosine = vec![0.0; w * h];
        for v in 0..h {
            for u in 0..w {
                let ray = rotation * k.ray(u as u32, v as u32);
                if let Some((z, cos)) = scene.cast(&origin, &ray, cfg) {
                    if z >= cfg.min_depth {
                        depth[v * w + u] = z;
                        cosine[v * w + u] = cos;
                    }
                }
            }
        }
        ExactDepth {
            width: w,
            height: h,
            depth,
            cosine,
        }
    }

    /// The pixels with depth on a depth discontinuity (a step over `edge_jump`, or a neighbour
    /// without depth): stereo matching fails on both sides of one.
    fn depth_edges(&self, edge_jump: f64) -> Vec<bool> {
        let (w, h, depth) = (self.width, self.height, &self.depth);
        let mut on_edge = vec![false; w * h];
        let jump = |a: f64, b: f64| a.is_nan() != b.is_nan() || (a - b).abs() > edge_jump;
        for v in 0..h {
            for u in 0..w {
                let here = depth[v * w + u];
                let neighbours = [
                    (u + 1 < w).then(|| v * w + u + 1),
                    (v + 1 < h).then(|| (v + 1) * w + u),
                ];
                if here.is_nan() {
                    // Its valid neighbours mark the jump themselves (left and up are looked at below).
                    for neighbour in neighbours.into_iter().flatten() {
                        if !depth[neighbour].is_nan() {
                            on_edge[neighbour] = true;
                        }
                    }
                    continue;
                }
                // Both pixels of a jump lose their depth (a neighbour without depth has none to lose).
                for neighbour in neighbours.into_iter().flatten() {
                    if jump(here, depth[neighbour]) {
                        on_edge[v * w + u] = true;
                        on_edge[neighbour] |= !depth[neighbour].is_nan();
                    }
                }
            }
        }
        on_edge
    }

    /// The pixels within `band` of an edge pixel (`on_edge`), which drop out.
    fn edge_band(&self, on_edge: &[bool], band: usize) -> Vec<bool> {
        let (w, h) = (self.width, self.height);
        let mut dropped_edge = vec![false; w * h];
        if band > 0 {
            for v in 0..h {
                for u in 0..w {
                    if !on_edge[v * w + u] {
                        continue;
                    }
                    for vv in v.saturating_sub(band - 1)..(v + band).min(h) {
                        for uu in u.saturating_sub(band - 1)..(u + band).min(w) {
                            dropped_edge[vv * w + uu] = true;
                        }
                    }
                }
            }
        }
        dropped_edge
    }

    /// The points the camera returns (optical frame): each pixel with depth, off the edges'
    /// band, that survives the grazing and random dropouts, with its stereo noise (`fx`: the
    /// full-resolution focal length the disparity error is in), within the depth range.
    fn measure(
        &self,
        dropped_edge: &[bool],
        k: &DepthIntrinsics,
        fx: f64,
        cfg: &CaptureParams,
        seed: u64,
    ) -> Vec<Point3<f64>> {
        let (w, h) = (self.width, self.height);
        let cos_start = cfg.grazing_start_deg.to_radians().cos();
        let cos_limit = cfg.grazing_limit_deg.to_radians().cos();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise_per_z2 = cfg.subpixel_rms / (fx * cfg.baseline);
        let mut points = Vec::new();
        for v in 0..h {
            for u in 0..w {
                let i = v * w + u;
                let z = self.depth[i];
                // Draw for every pixel so that one pixel's fate never shifts another's noise.
                let dropout_draw: f64 = rng.random();
                let noise: f64 = StandardNormal.sample(&mut rng);
                if z.is_nan() || dropped_edge[i] {
                    continue;
                }
                let cosine = self.cosine[i];
                let grazing = if cosine >= cos_start {
                    0.0
                } else if cosine <= cos_limit {
                    1.0
                } else {
                    (cos_start - cosine) / (cos_start - cos_limit)
                };
                if dropout_draw < grazing.max(cfg.random_dropout) {
                    continue;
                }
                let measured = z + noise * noise_per_z2 * z * z;
                if measured < cfg.min_depth || measured > cfg.max_depth {
                    continue;
                }
                points.push(Point3::from(k.ray(u as u32, v as u32) * measured));
            }
        }
        points
    }
}

/// The optical-frame pose (`world <- optical`: z forward, x right, y down) of a camera at
/// `position` looking at `target`, level (its x axis horizontal), as a calibrated camera of the
/// cell would be mounted. `None` when the camera would look straight up or down (no level
/// orientation) or `target` is `position`.
pub fn look_at_optical_pose(position: Point3<f64>, target: Point3<f64>) -> Option<Pose> {
    let forward = (target - position).try_normalize(1e-12)?;
    let right = forward.cross(&Vector3::z()).try_normalize(1e-9)?;
    let down = forward.cross(&right);
    let rotation =
        nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[right, down, forward]));
    Some(Pose::from_parts(
        position.coords.into(),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

/// How wrong a simulated calibration is: a translation of exactly `translation` metres and a
/// rotation of exactly `rotation` radians (about the camera's centre), in random directions.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ExtrinsicsError {
    /// Translation error, m.
    pub translation: f64,
    /// Rotation error, rad.
    pub rotation: f64,
}

fn random_unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            StandardNormal.sample(rng),
            StandardNormal.sample(rng),
            StandardNormal.sample(rng),
        );
        if let Some(u) = v.try_normalize(1e-9) {
            return u;
        }
    }
}

/// `extrinsics` with `error` applied (seeded directions): the pose becomes
/// `(t + dt, Exp(dw) R)` with `|dt| = error.translation` and `|dw| = error.rotation`.
pub fn perturb_extrinsics(
    extrinsics: &CameraExtrinsics,
    error: &ExtrinsicsError,
    seed: u64,
) -> CameraExtrinsics {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dt = random_unit(&mut rng) * error.translation;
    let dw = random_unit(&mut rng) * error.rotation;
    let pose = extrinsics.pose();
    let perturbed = Pose::from_parts(
        (pose.translation.vector + dt).into(),
        so3_exp(&dw) * pose.rotation,
    );
    let t = perturbed.translation.vector;
    CameraExtrinsics {
        translation: [t.x, t.y, t.z],
        rotation: quat_xyzw(&perturbed),
        ..extrinsics.clone()
    }
}

/// What `write_camera_captures` wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct WrittenCaptures {
    /// One PLY per camera (`cam1.ply`, `cam2.ply`, ...: the extrinsics file's cameras in name
    /// order), points in that camera's optical frame.
    pub clouds: Vec<PathBuf>,
    /// `extrinsics.yaml`: the calibration the clouds should be fused with (the true one, with
    /// the error applied to every camera after the first).
    pub extrinsics: PathBuf,
    /// Number of points per cloud.
    pub point_counts: Vec<usize>,
}

/// Captures `mesh` from every camera of `extrinsics` (the true poses) and writes the clouds and
/// an extrinsics file to `out_dir` (created if missing). Every camera but the first gets
/// `error` in the written extrinsics, since the fusion refines the others against the first.
/// Camera `i` uses seed `seed + i`.
pub fn write_camera_captures(
    mesh: &Mesh,
    extrinsics: &Extrinsics,
    out_dir: &Path,
    cfg: &CaptureParams,
    seed: u64,
    error: &ExtrinsicsError,
) -> Result<WrittenCaptures, CaptureError> {
    let scene = CaptureScene::new(mesh)?;
    std::fs::create_dir_all(out_dir).map_err(|source| CloudError::Io {
        path: out_dir.to_path_buf(),
        action: "create",
        source,
    })?;
    let mut written = extrinsics.clone();
    let mut clouds = Vec::new();
    let mut point_counts = Vec::new();
    for (i, (name, camera)) in extrinsics.cameras.iter().enumerate() {
        let shot = capture(&scene, &camera.pose(), cfg, seed.wrapping_add(i as u64))?;
        let path = out_dir.join(format!("cam{}.ply", i + 1));
        shot.write_ply(&path)?;
        clouds.push(path);
        point_counts.push(shot.points.len());
        if i > 0 {
            let perturbed = perturb_extrinsics(camera, error, seed.wrapping_add(1000 + i as u64));
            written.cameras.insert(name.clone(), perturbed);
        }
    }
    let path = out_dir.join("extrinsics.yaml");
    let text = serde_yaml::to_string(&written).map_err(|e| CaptureError::Extrinsics {
        path: path.clone(),
        detail: e.to_string(),
    })?;
    std::fs::write(&path, text).map_err(|e| CaptureError::Extrinsics {
        path: path.clone(),
        detail: e.to_string(),
    })?;
    Ok(WrittenCaptures {
        clouds,
        extrinsics: path,
        point_counts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::pose_from_xyz_quat;

    fn looking_down(height: f64) -> Pose {
        // Optical z along world -z: x right = world x, y down = world -y.
        pose_from_xyz_quat([0.0, 0.0, height], [1.0, 0.0, 0.0, 0.0]).unwrap()
    }

    #[test]
    fn look_at_poses_point_the_optical_axis_at_the_target_and_stay_level() {
        let (c, t) = (Point3::new(0.8, 0.46, 0.8), Point3::new(0.0, 0.0, 0.1));
        let pose = look_at_optical_pose(c, t).unwrap();
        let forward = pose.rotation * Vector3::z();
        assert!((forward - (t - c).normalize()).norm() < 1e-12);
        assert!((pose.rotation * Vector3::x()).z.abs() < 1e-12, "x axis not level");
        assert!(
            (pose.rotation * Vector3::y()).z < 0.0,
            "image down is not world down"
        );
        assert!((pose * Point3::origin() - c).norm() < 1e-12);
        assert!(look_at_optical_pose(c, c).is_none());
        assert!(look_at_optical_pose(Point3::new(0.0, 0.0, 1.0), Point3::origin()).is_none());
    }

    #[test]
    fn the_table_edge_faces_are_seen_from_the_side() {
        let table = TableTop::default();
        // From 1 m beyond the +x edge at mid-thickness, looking along -x: the edge face.
        let origin = Point3::new(1.6, 0.0, -0.02);
        let (s, cos) = table.cast(&origin, &Vector3::new(-1.0, 0.0, 0.0), 6.0).unwrap();
        assert!((s - 1.0).abs() < 1e-12 && (cos - 1.0).abs() < 1e-12, "{s} {cos}");
        // Below the slab or beside the table there is nothing.
        assert!(table
            .cast(&Point3::new(1.6, 0.0, -0.05), &Vector3::new(-1.0, 0.0, 0.0), 6.0)
            .is_none());
        assert!(table
            .cast(&Point3::new(1.6, 0.5, -0.02), &Vector3::new(-1.0, 0.0, 0.0), 6.0)
            .is_none());
        // From inside the slab's footprint the faces are back faces.
        assert!(table
            .cast(&Point3::new(0.0, 0.0, -0.02), &Vector3::new(1.0, 0.0, 0.0), 6.0)
            .is_none());
        // A top without thickness has no edge.
        let thin = TableTop {
            thickness: 0.0,
            ..table
        };
        assert!(thin.cast(&origin, &Vector3::new(-1.0, 0.0, 0.0), 6.0).is_none());
    }

    #[test]
    fn intrinsics_match_the_d455_field_of_view() {
        let k = DepthIntrinsics::full_resolution(&CaptureParams::default());
        assert!(((k.cx / k.fx).atan().to_degrees() - 43.5).abs() < 1e-9);
        assert!(((k.cy / k.fy).atan().to_degrees() - 29.0).abs() < 1e-9);
        let d = k.decimated(2);
        assert_eq!((d.width, d.height), (424, 240));
        assert!((d.fx - k.fx / 2.0).abs() < 1e-12);
    }

    #[test]
    fn a_flat_table_seen_from_above_is_at_the_right_depth() {
        let cfg = CaptureParams {
            decimation: 4,
            subpixel_rms: 0.0,
            random_dropout: 0.0,
            floor: None,
            ..CaptureParams::default()
        };
        // A small box far off to the side so the mesh is valid but unseen.
        let mesh = Mesh::cuboid(Point3::new(5.0, 5.0, 0.1), Vector3::repeat(0.05));
        let shot = capture(&CaptureScene::new(&mesh).unwrap(), &looking_down(1.0), &cfg, 0).unwrap();
        assert!(!shot.points.is_empty());
        for p in &shot.points {
            assert!((p.z - 1.0).abs() < 1e-6, "depth {}", p.z);
        }
        // The table (1.2 x 0.8) fills the 87 x 58 deg view at 1 m (1.9 x 1.1 m) only partly.
        let k = shot.intrinsics;
        let share = shot.points.len() as f64 / (k.width * k.height) as f64;
        let expected = (1.2 / (2.0 * 43.5f64.to_radians().tan())) * (0.8 / (2.0 * 29f64.to_radians().tan()));
        assert!(
            (share - expected).abs() < 0.03,
            "share {share} expected {expected}"
        );
    }

    #[test]
    fn the_floor_is_seen_past_the_table_edges() {
        let cfg = CaptureParams {
            decimation: 4,
            subpixel_rms: 0.0,
            random_dropout: 0.0,
            ..CaptureParams::default()
        };
        let mesh = Mesh::cuboid(Point3::new(5.0, 5.0, 0.1), Vector3::repeat(0.05));
        let shot = capture(&CaptureScene::new(&mesh).unwrap(), &looking_down(1.0), &cfg, 0).unwrap();
        let floor = shot.points.iter().filter(|p| (p.z - 1.75).abs() < 1e-6).count();
        let table = shot.points.iter().filter(|p| (p.z - 1.0).abs() < 1e-6).count();
        assert!(floor > 0 && table > 0, "floor {floor}, table {table}");
        // Straight down, every pixel but the edge bands returns: the table, its edge faces or the floor.
        let k = shot.intrinsics;
        assert!(shot.points.len() as f64 > 0.9 * (k.width * k.height) as f64);
        let bad = CaptureParams {
            floor: Some(-0.5),
            ..cfg
        };
        let err = capture(&CaptureScene::new(&mesh).unwrap(), &looking_down(1.0), &bad, 0).unwrap_err();
        assert!(err.to_string().contains("floor"), "{err}");
    }

    #[test]
    fn noise_grows_with_depth_squared_as_configured() {
        let cfg = CaptureParams {
            decimation: 2,
            random_dropout: 0.0,
            table: Some(TableTop {
                centre: [0.0, 0.0],
                size: [20.0, 20.0],
                thickness: 0.04,
            }),
            ..CaptureParams::default()
        };
        let mesh = Mesh::cuboid(Point3::new(50.0, 50.0, 0.1), Vector3::repeat(0.05));
        let scene = CaptureScene::new(&mesh).unwrap();
        let k = DepthIntrinsics::full_resolution(&cfg);
        for height in [1.0, 2.0] {
            let shot = capture(&scene, &looking_down(height), &cfg, 7).unwrap();
            let rms = (shot.points.iter().map(|p| (p.z - height).powi(2)).sum::<f64>()
                / shot.points.len() as f64)
                .sqrt();
            let expected = height * height * cfg.subpixel_rms / (k.fx * cfg.baseline);
            assert!(
                (rms / expected - 1.0).abs() < 0.05,
                "at {height} m rms {rms} expected {expected}"
            );
        }
        // Within the D455's specification: under 2 % RMS at 4 m.
        assert!(16.0 * cfg.subpixel_rms / (k.fx * cfg.baseline) < 0.02 * 4.0);
    }

    #[test]
    fn edges_and_grazing_surfaces_drop_out() {
        let cfg = CaptureParams {
            decimation: 2,
            subpixel_rms: 0.0,
            random_dropout: 0.0,
            ..CaptureParams::default()
        };
        // A 20 cm cube on the table seen from above: its top is 0.8 m away, the table 1 m.
        let mesh = Mesh::cuboid(Point3::new(0.0, 0.0, 0.1), Vector3::repeat(0.1));
        let shot = capture(&CaptureScene::new(&mesh).unwrap(), &looking_down(1.0), &cfg, 0).unwrap();
        let near_edge = shot
            .points
            .iter()
            .filter(|p| {
                let world = Point3::new(p.x, -p.y, 1.0 - p.z);
                (world.x.abs() - 0.1).abs() < 0.002 && world.y.abs() < 0.09
            })
            .count();
        assert_eq!(near_edge, 0, "points within 2 mm of the cube's top edges survive");
        let top = shot.points.iter().filter(|p| (p.z - 0.8).abs() < 1e-4).count();
        assert!(top > 100, "cube top has {top} points");
        // Side walls are seen at grazing angles from straight above: none survive.
        let walls = shot.points.iter().filter(|p| p.z > 0.81 && p.z < 0.99).count();
        assert_eq!(walls, 0);
    }

    #[test]
    fn captures_are_reproducible_and_seed_dependent() {
        let cfg = CaptureParams {
            decimation: 8,
            ..CaptureParams::default()
        };
        let mesh = Mesh::cuboid(Point3::new(0.0, 0.0, 0.1), Vector3::repeat(0.1));
        let scene = CaptureScene::new(&mesh).unwrap();
        let a = capture(&scene, &looking_down(1.0), &cfg, 3).unwrap();
        assert_eq!(a, capture(&scene, &looking_down(1.0), &cfg, 3).unwrap());
        assert_ne!(a, capture(&scene, &looking_down(1.0), &cfg, 4).unwrap());
    }

    #[test]
    fn perturbation_has_the_requested_size() {
        let ext = CameraExtrinsics {
            frame_id: "cam".into(),
            translation: [0.85, 0.55, 0.75],
            rotation: [-0.419378, -0.770878, 0.421157, 0.229121],
            reprojection_rms_px: 0.4,
            calibrated_at: None,
        };
        let error = ExtrinsicsError {
            translation: 0.015,
            rotation: 1.5f64.to_radians(),
        };
        let p = perturb_extrinsics(&ext, &error, 11);
        let (a, b) = (ext.pose(), p.pose());
        assert!(((a.translation.vector - b.translation.vector).norm() - 0.015).abs() < 1e-12);
        assert!((a.rotation.angle_to(&b.rotation) - error.rotation).abs() < 1e-6);
    }

    #[test]
    fn bad_parameters_and_meshes_are_named() {
        let mesh = Mesh::cuboid(Point3::origin(), Vector3::repeat(0.1));
        let scene = CaptureScene::new(&mesh).unwrap();
        let cfg = CaptureParams {
            decimation: 0,
            ..CaptureParams::default()
        };
        let err = capture(&scene, &looking_down(1.0), &cfg, 0).unwrap_err();
        assert!(err.to_string().contains("decimation"), "{err}");
        let broken = Mesh {
            vertices: vec![Point3::origin()],
            triangles: vec![[0, 1, 2]],
        };
        assert!(matches!(
            CaptureScene::new(&broken),
            Err(CaptureError::InvalidMesh { .. })
        ));
        assert!(matches!(
            CaptureScene::new(&Mesh::default()),
            Err(CaptureError::InvalidMesh { .. })
        ));
    }
}
