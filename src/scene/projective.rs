//! Projective integration, as nvblox does it (Millane et al., ICRA 2024): each camera's cloud
//! becomes a range image, and every voxel of the blocks near the surface it shows is projected
//! into that image and takes the distance to the surface seen along its pixel.
//!
//! The clouds need not be organised, so the image is built from the points themselves: a
//! pinhole grid over the tangent-plane coordinates `x/z`, `y/z` of the camera's optical frame
//! (as `cloud::views::DepthView` bins them), its pitch a voxel at the points' median depth by
//! default. Each pixel keeps the mean of its points within a truncation distance of the nearest
//! one (a z-buffer that averages the noise of the surface in front and drops what lies behind a
//! silhouette). Its surface point is the mean over the pixels around it on the same surface,
//! and its normal the cross product of the tangents between the surface points a few pixels
//! either side, so no plane is fitted per point.
//!
//! A voxel whose centre lies, along its pixel's ray, from `max_carve_distance` plus the
//! truncation in front of the surface to the truncation behind it is updated, as a ray through
//! it would update it: with the distance to the pixel's surface plane (point-to-plane) or along
//! the ray, truncated, with the drop-off behind the surface, weighted by the cosine of the
//! incidence. Within the truncation band the distance is the bilinear blend of the four pixels
//! around the voxel's projection that lie on the same surface. Pixels at a depth edge (the
//! object's silhouette, the table beside it) weigh as a grazing ray does: a voxel up to a pixel
//! outside a silhouette reads the silhouette's pixel, which without that put a 5 cm sphere's
//! surface 3 mm out where one view's silhouette crossed another view's face.
//!
//! The blocks updated are those whose box meets the part of the view between those depths,
//! found per tile of pixels and depth slab, not per voxel; a block whose footprint's pixels
//! are all out of reach is skipped before its voxels, and blocks that end up with no
//! observation are dropped again.

use std::sync::Mutex;

use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use tracing::debug;

use super::tsdf::{
    drop_off, fuse, Block, ImagePitch, IntegrationStats, TsdfParams, TsdfVolume, Voxel, VoxelIndex,
    BLOCK_SIDE,
};
use crate::geometry::Pose;

/// Points whose tangent-plane coordinate exceeds this (about 76 deg off the optical axis) are
/// left out: no depth camera sees that wide, and they would only grow the image.
const MAX_TANGENT: f64 = 4.0;

/// Largest number of pixels an image holds; a finer pitch is coarsened to fit.
const MAX_PIXELS: usize = 4_000_000;

/// Pixels along each edge of the tiles blocks are allocated for: a tile is about half a block
/// wide at the median depth, so each depth slab's box meets few blocks it does not need.
const TILE: usize = 4;

/// Voxels nearer the camera than this (m, along the optical axis) are not updated.
const NEAR: f64 = 1e-3;

/// The cosine of the incidence an observation's weight never falls below (as ray casting).
const MIN_INCIDENCE: f32 = 0.05;

/// Blocks each worker takes at a time.
const CHUNK: usize = 32;

/// One camera's cloud binned into a pinhole grid over tangent-plane coordinates.
pub(super) struct RangeImage {
    /// Pixels per tangent-plane unit (one over the pitch).
    per_pitch: f64,
    /// Tangent-plane coordinates of the first pixel's corner.
    origin: [f64; 2],
    cols: usize,
    rows: usize,
    /// Optical depth of each pixel's surface, m: the mean of its points within a truncation of
    /// the nearest; infinite where no point fell.
    depth: Vec<f32>,
    /// Each pixel's surface point in the optical frame: the mean of the points in the pixels
    /// within `smoothing_radius_px` on the same surface.
    point: Vec<[f32; 3]>,
    /// Each pixel's unit surface normal, facing the camera; zero where the neighbours do not
    /// give one.
    normal: Vec<[f32; 3]>,
    /// Nearest and farthest depth per `TILE` x `TILE` tile of pixels (row-major over
    /// `tile_cols`), infinite and minus infinite where no pixel holds one: what a block's
    /// footprint may read, to skip the blocks the view does not reach at all.
    tiles: Vec<(f32, f32)>,
    tile_cols: usize,
    /// Each pixel's observation weight: the cosine of the incidence (at least
    /// `MIN_INCIDENCE`; that at depth edges); 1 everywhere without point-to-plane.
    weight: Vec<f32>,
}

/// A camera point's tangent-plane coordinates, `None` for a point the image ignores (not
/// finite, at or behind the origin, or wider than `MAX_TANGENT`).
#[inline]
fn tangent(p: &Point3<f64>) -> Option<(f64, f64)> {
    let usable = p.z > 1e-6 && p.coords.iter().all(|c| c.is_finite());
    let (u, v) = (p.x / p.z, p.y / p.z);
    (usable && u.abs() <= MAX_TANGENT && v.abs() <= MAX_TANGENT).then_some((u, v))
}

impl RangeImage {
    /// The image of `points` (optical frame, every one with a [`tangent`]); `None` when there
    /// are none.
    pub(super) fn new(points: &[Point3<f64>], params: &TsdfParams) -> Option<RangeImage> {
        let mut image = RangeImage::grid(points, params)?;
        let sums = image.bin(points, params.truncation() as f32);
        let gate = (params.depth_edge_truncations * params.truncation()) as f32;
        image.smooth(&sums, params.smoothing_radius_px, gate);
        if params.point_to_plane {
            image.normals(params.normal_radius_voxels as usize, gate);
        }
        image.tile_depths();
        Some(image)
    }

    /// The empty grid covering the points' tangent-plane extent at the pitch `params` ask for.
    fn grid(points: &[Point3<f64>], params: &TsdfParams) -> Option<RangeImage> {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for (u, v) in points.iter().filter_map(tangent) {
            lo = [lo[0].min(u), lo[1].min(v)];
            hi = [hi[0].max(u), hi[1].max(v)];
        }
        if lo[0] > hi[0] {
            return None;
        }
        let mut pitch = match params.image_pitch {
            ImagePitch::Voxels(n) => {
                let mut z: Vec<f64> = points.iter().map(|p| p.z).collect();
                let mid = z.len() / 2;
                let median = *z.select_nth_unstable_by(mid, f64::total_cmp).1;
                n * params.voxel_size / median
            }
            ImagePitch::PointSpacing => ((hi[0] - lo[0]) * (hi[1] - lo[1]) / points.len() as f64).sqrt(),
        };
        // A degenerate extent (one point, a line) still gets a pitch of a voxel at 1 m.
        if !(pitch > 1e-7 && pitch.is_finite()) {
            pitch = params.voxel_size;
        }
        let cells = |pitch: f64| {
            [
                ((hi[0] - lo[0]) / pitch).floor() as usize + 1,
                ((hi[1] - lo[1]) / pitch).floor() as usize + 1,
            ]
        };
        while cells(pitch)[0].saturating_mul(cells(pitch)[1]) > MAX_PIXELS {
            pitch *= 2.0;
        }
        let [cols, rows] = cells(pitch);
        let n = cols * rows;
        Some(RangeImage {
            per_pitch: 1.0 / pitch,
            origin: lo,
            cols,
            rows,
            depth: vec![f32::INFINITY; n],
            point: vec![[0.0; 3]; n],
            normal: vec![[0.0; 3]; n],
            weight: vec![1.0; n],
            tiles: Vec::new(),
            tile_cols: cols.div_ceil(TILE),
        })
    }

    /// The pixel a point with tangent-plane coordinates `(u, v)` falls in (clamped to the
    /// grid, which covers every point).
    #[inline]
    fn pixel_of(&self, u: f64, v: f64) -> usize {
        let col = (((u - self.origin[0]) * self.per_pitch) as usize).min(self.cols - 1);
        let row = (((v - self.origin[1]) * self.per_pitch) as usize).min(self.rows - 1);
        row * self.cols + col
    }

    /// Bins the points: each pixel's nearest depth, then the sum and count of its points within
    /// `gate` (m) of that depth. Sets `depth` to their mean depth; returns the sums and counts.
    fn bin(&mut self, points: &[Point3<f64>], gate: f32) -> Vec<[f32; 4]> {
        let pixels: Vec<u32> = points
            .iter()
            .map(|p| {
                let (u, v) = tangent(p).expect("image points have tangent coordinates");
                self.pixel_of(u, v) as u32
            })
            .collect();
        for (p, &i) in points.iter().zip(&pixels) {
            let d = &mut self.depth[i as usize];
            *d = d.min(p.z as f32);
        }
        let mut sums = vec![[0.0f32; 4]; self.depth.len()];
        for (p, &i) in points.iter().zip(&pixels) {
            if (p.z as f32) <= self.depth[i as usize] + gate {
                let s = &mut sums[i as usize];
                *s = [
                    s[0] + p.x as f32,
                    s[1] + p.y as f32,
                    s[2] + p.z as f32,
                    s[3] + 1.0,
                ];
            }
        }
        for (d, s) in self.depth.iter_mut().zip(&sums) {
            if s[3] > 0.0 {
                *d = s[2] / s[3];
            }
        }
        sums
    }

    /// Sets each pixel's surface point to the mean of the points binned within `radius`
    /// pixels whose depth is within `gate` of its own.
    fn smooth(&mut self, sums: &[[f32; 4]], radius: usize, gate: f32) {
        let (cols, rows) = (self.cols, self.rows);
        for row in 0..rows {
            for col in 0..cols {
                let i = row * cols + col;
                let d = self.depth[i];
                if !d.is_finite() {
                    continue;
                }
                let mut acc = [0.0f32; 4];
                for r in row.saturating_sub(radius)..(row + radius + 1).min(rows) {
                    for c in col.saturating_sub(radius)..(col + radius + 1).min(cols) {
                        let j = r * cols + c;
                        if (self.depth[j] - d).abs() <= gate {
                            let s = &sums[j];
                            acc = [acc[0] + s[0], acc[1] + s[1], acc[2] + s[2], acc[3] + s[3]];
                        }
                    }
                }
                self.point[i] = [acc[0] / acc[3], acc[1] / acc[3], acc[2] / acc[3]];
            }
        }
    }

    /// Sets each pixel's normal from the tangents between the surface points `radius` pixels
    /// either side along the rows and the columns (one-sided where a side is off the surface),
    /// turned towards the camera, and its weight to the cosine of the incidence.
    fn normals(&mut self, radius: usize, gate: f32) {
        let (cols, rows) = (self.cols, self.rows);
        let at = |i: usize| Vector3::from(self.point[i]);
        let mut normal = vec![[0.0f32; 3]; self.depth.len()];
        // Pixels left without a normal are cut off on both sides of a row or column: edges.
        let mut weight = vec![MIN_INCIDENCE; self.depth.len()];
        for row in 0..rows {
            for col in 0..cols {
                let i = row * cols + col;
                let d = self.depth[i];
                if !d.is_finite() {
                    continue;
                }
                let same = |j: usize| (self.depth[j] - d).abs() <= gate;
                let pick = |j: Option<usize>| j.filter(|&j| same(j)).unwrap_or(i);
                let left = pick(col.checked_sub(radius).map(|c| row * cols + c));
                let right = pick((col + radius < cols).then(|| i + radius));
                let up = pick(row.checked_sub(radius).map(|r| r * cols + col));
                let down = pick((row + radius < rows).then(|| i + radius * cols));
                if left == right || up == down {
                    continue;
                }
                let n = (at(down) - at(up)).cross(&(at(right) - at(left)));
                let Some(n) = n.try_normalize(1e-12) else {
                    continue;
                };
                let p = at(i);
                let n = if n.dot(&p) > 0.0 { -n } else { n };
                normal[i] = [n.x, n.y, n.z];
                // A pixel at a depth edge (a side off its surface) is where the surface turns
                // away from the camera or is cut off by a nearer one: seen at grazing incidence
                // whatever its one-sided tangents say, and its nearest-pixel lookups reach up to
                // a pixel beyond the silhouette.
                let edge = [left, right, up, down].contains(&i);
                weight[i] = if edge {
                    MIN_INCIDENCE
                } else {
                    (-n.dot(&p) / p.norm()).max(MIN_INCIDENCE)
                };
            }
        }
        self.normal = normal;
        self.weight = weight;
    }

    /// Fills `tiles`.
    fn tile_depths(&mut self) {
        let tile_rows = self.rows.div_ceil(TILE);
        let mut tiles = vec![(f32::INFINITY, f32::NEG_INFINITY); self.tile_cols * tile_rows];
        for row in 0..self.rows {
            for col in 0..self.cols {
                let d = self.depth[row * self.cols + col];
                if d.is_finite() {
                    let t = &mut tiles[(row / TILE) * self.tile_cols + col / TILE];
                    *t = (t.0.min(d), t.1.max(d));
                }
            }
        }
        self.tiles = tiles;
    }

    /// The nearest and farthest depth over the tiles that pixel columns `cols` and rows
    /// `rows` (inclusive, clamped to the image) touch; `None` where none holds one.
    fn depth_range(&self, cols: [f64; 2], rows: [f64; 2]) -> Option<(f32, f32)> {
        let clamp = |x: f64, n: usize| (x.max(0.0) as usize).min(n - 1) / TILE;
        if cols[1] < 0.0 || rows[1] < 0.0 || cols[0] >= self.cols as f64 || rows[0] >= self.rows as f64 {
            return None;
        }
        let (c0, c1) = (clamp(cols[0], self.cols), clamp(cols[1], self.cols));
        let (r0, r1) = (clamp(rows[0], self.rows), clamp(rows[1], self.rows));
        let (mut near, mut far) = (f32::INFINITY, f32::NEG_INFINITY);
        for r in r0..=r1 {
            for &(n, f) in &self.tiles[r * self.tile_cols + c0..=r * self.tile_cols + c1] {
                near = near.min(n);
                far = far.max(f);
            }
        }
        near.is_finite().then_some((near, far))
    }

    /// Pixels holding a depth.
    fn observed(&self) -> usize {
        self.depth.iter().filter(|d| d.is_finite()).count()
    }
}

/// What the voxel update reads: the image, the camera and the constants of `TsdfParams`.
struct Kernel<'a> {
    image: &'a RangeImage,
    /// World to optical frame.
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
    voxel_size: f64,
    truncation: f64,
    /// How far in front of the surface (along the ray) voxels are updated: the carve and the
    /// truncation band.
    reach: f64,
    gate: f32,
    params: &'a TsdfParams,
}

impl Kernel<'_> {
    /// Updates every voxel of block `key` the image observes; returns how many it updated.
    fn update_block(&self, key: VoxelIndex, block: &mut Block) -> usize {
        let side = BLOCK_SIDE as usize;
        let h = self.voxel_size;
        let corner = Vector3::from(key.map(|c| (c * BLOCK_SIDE) as f64 * h));
        let first = corner + Vector3::repeat(0.5 * h);
        let inside = self.params.bounds.is_none_or(|b| {
            let top = corner + Vector3::repeat(BLOCK_SIDE as f64 * h);
            (0..3).all(|k| corner[k] >= b.min[k] && top[k] <= b.max[k])
        });
        let base = self.rotation * first + self.translation;
        let steps = [0, 1, 2].map(|k| self.rotation.column(k) * h);
        if !self.reaches(&(self.rotation * corner + self.translation), &steps) {
            return 0;
        }
        let mut updates = 0;
        for z in 0..side {
            for y in 0..side {
                let row = base + steps[1] * y as f64 + steps[2] * z as f64;
                for x in 0..side {
                    if !inside {
                        let centre = Point3::from(first + Vector3::new(x as f64, y as f64, z as f64) * h);
                        if self.params.bounds.is_some_and(|b| !b.contains(&centre)) {
                            continue;
                        }
                    }
                    let c = row + steps[0] * x as f64;
                    let voxel = &mut block.voxels[x + side * (y + side * z)];
                    updates += self.update_voxel(&c, voxel) as usize;
                }
            }
        }
        updates
    }

    /// Whether any voxel of the block with lowest corner `corner` (optical frame, `steps` a
    /// voxel along each of its edges) may be observed: some pixel under the block's footprint
    /// holds a depth within reach of the block's depths. A block's projection is the hull of
    /// its corners', so the tiles under the corners' box hold every pixel its voxels read.
    fn reaches(&self, corner: &Vector3<f64>, steps: &[Vector3<f64>; 3]) -> bool {
        let image = self.image;
        let side = BLOCK_SIDE as f64;
        let (mut z, mut cols, mut rows) = (
            [f64::INFINITY, f64::NEG_INFINITY],
            [f64::INFINITY, f64::NEG_INFINITY],
            [f64::INFINITY, f64::NEG_INFINITY],
        );
        for k in 0..8 {
            let c = corner
                + steps[0] * (side * (k & 1) as f64)
                + steps[1] * (side * ((k >> 1) & 1) as f64)
                + steps[2] * (side * ((k >> 2) & 1) as f64);
            if c.z <= NEAR {
                // Part of the block is behind the camera: no cheap footprint, so no cull.
                return true;
            }
            let (col, row) = (
                (c.x / c.z - image.origin[0]) * image.per_pitch,
                (c.y / c.z - image.origin[1]) * image.per_pitch,
            );
            z = [z[0].min(c.z), z[1].max(c.z)];
            cols = [cols[0].min(col), cols[1].max(col)];
            rows = [rows[0].min(row), rows[1].max(row)];
        }
        let Some((near, far)) = image.depth_range(cols, rows) else {
            return false;
        };
        // The depth difference along the ray is at least the one along the optical axis.
        z[0] <= far as f64 + self.truncation && z[1] >= near as f64 - self.reach
    }

    /// Fuses the observation of the voxel at `c` (optical frame) into `voxel`; false where the
    /// image does not observe it.
    #[inline]
    fn update_voxel(&self, c: &Vector3<f64>, voxel: &mut Voxel) -> bool {
        let image = self.image;
        if c.z <= NEAR {
            return false;
        }
        let inverse = 1.0 / c.z;
        let (u, v) = (c.x * inverse, c.y * inverse);
        let (fu, fv) = (
            (u - image.origin[0]) * image.per_pitch,
            (v - image.origin[1]) * image.per_pitch,
        );
        if !(fu >= 0.0 && fv >= 0.0) {
            return false;
        }
        let (col, row) = (fu as usize, fv as usize);
        if col >= image.cols || row >= image.rows {
            return false;
        }
        let pixel = row * image.cols + col;
        let depth = image.depth[pixel] as f64;
        // Along the ray the distance is the depth difference times the ray's length per unit
        // depth (at least 1): the depth difference alone already rules most voxels out.
        let dz = depth - c.z;
        if !(dz <= self.reach && dz >= -self.truncation) {
            return false;
        }
        let scale = (1.0 + u * u + v * v).sqrt();
        let along = dz * scale;
        if along > self.reach || along < -self.truncation {
            return false;
        }
        let (sdf, weight) = if self.params.interpolate && along.abs() < self.truncation {
            self.blended(c, fu, fv, image.depth[pixel], scale)
        } else {
            (self.observation(c, pixel, along), image.weight[pixel])
        };
        if sdf < -self.truncation {
            return false;
        }
        let w = weight * drop_off(self.params, sdf);
        if w <= 0.0 {
            return false;
        }
        fuse(voxel, sdf.min(self.truncation) as f32, w, self.params.max_weight);
        true
    }

    /// The distance of `c` to pixel `pixel`'s surface: to its plane where it has a normal,
    /// else `along` (the distance along the ray to it).
    #[inline]
    fn observation(&self, c: &Vector3<f64>, pixel: usize, along: f64) -> f64 {
        let n = self.image.normal[pixel];
        if n == [0.0; 3] {
            return along;
        }
        let p = self.image.point[pixel];
        (0..3).map(|k| (c[k] - p[k] as f64) * n[k] as f64).sum()
    }

    /// The bilinear blend, over the four pixels whose centres surround `(fu, fv)` (pixel
    /// units) and whose depth is within the gate of `depth`, of their distances and weights;
    /// `scale` is the voxel's ray length per unit depth.
    fn blended(&self, c: &Vector3<f64>, fu: f64, fv: f64, depth: f32, scale: f64) -> (f64, f32) {
        let image = self.image;
        let (gu, gv) = (fu - 0.5, fv - 0.5);
        let (c0, r0) = (gu.floor(), gv.floor());
        let (tu, tv) = (gu - c0, gv - r0);
        let (mut sdf, mut weight, mut total) = (0.0, 0.0, 0.0);
        for (dc, dr, b) in [
            (0, 0, (1.0 - tu) * (1.0 - tv)),
            (1, 0, tu * (1.0 - tv)),
            (0, 1, (1.0 - tu) * tv),
            (1, 1, tu * tv),
        ] {
            let (col, row) = (c0 as i64 + dc, r0 as i64 + dr);
            if col < 0 || row < 0 || col >= image.cols as i64 || row >= image.rows as i64 || b <= 0.0 {
                continue;
            }
            let pixel = row as usize * image.cols + col as usize;
            let d = image.depth[pixel];
            if (d - depth).abs() > self.gate {
                continue;
            }
            sdf += b * self.observation(c, pixel, (d as f64 - c.z) * scale);
            weight += b * image.weight[pixel] as f64;
            total += b;
        }
        (sdf / total, (weight / total) as f32)
    }
}

/// A pose at `origin` whose optical axis (z) is the mean direction of `points` from it: the
/// pinhole a cloud given without its camera's orientation is projected through.
pub(super) fn facing_pose(origin: &Point3<f64>, points: &[Point3<f64>]) -> Pose {
    let sum: Vector3<f64> = points
        .iter()
        .filter_map(|p| (p - origin).try_normalize(1e-12))
        .sum();
    let z = sum.try_normalize(1e-12).unwrap_or_else(Vector3::z);
    let least = (0..3)
        .min_by(|&a, &b| z[a].abs().total_cmp(&z[b].abs()))
        .unwrap_or(0);
    let x = z.cross(&Vector3::ith(least, 1.0)).normalize();
    let y = z.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Pose::from_parts(
        origin.coords.into(),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

impl TsdfVolume {
    /// Integrates one camera's cloud projectively (see the module's documentation): `points`
    /// in the optical frame, `camera_pose` its pose in the world.
    pub(super) fn integrate_projective(
        &mut self,
        camera_pose: &Pose,
        points: &[Point3<f64>],
    ) -> IntegrationStats {
        let bounds = self.params.bounds;
        let usable: Vec<Point3<f64>> = points
            .iter()
            .filter(|p| tangent(p).is_some() && bounds.is_none_or(|b| b.contains(&(camera_pose * *p))))
            .copied()
            .collect();
        let mut stats = IntegrationStats {
            points: usable.len(),
            ..IntegrationStats::default()
        };
        let Some(image) = RangeImage::new(&usable, &self.params) else {
            stats.blocks = self.block_count();
            return stats;
        };
        stats.rays = image.observed();
        let first_new = self.block_count();
        let touched = self.allocate_view(&image, camera_pose);
        stats.voxel_updates = self.update_blocks(&image, camera_pose, &touched);
        self.drop_empty_blocks_from(first_new);
        stats.blocks = self.block_count();
        debug!(
            points = stats.points,
            pixels = stats.rays,
            candidates = touched.iter().filter(|&&t| t).count(),
            updates = stats.voxel_updates,
            blocks = stats.blocks,
            "tsdf: integrated one camera projectively"
        );
        stats
    }

    /// Allocates the blocks whose box meets the view between the carve's start in front of
    /// the surface and the truncation behind it, tile by tile of the image and slab by slab of
    /// depth; returns, per block slot, whether this view may update it.
    fn allocate_view(&mut self, image: &RangeImage, camera_pose: &Pose) -> Vec<bool> {
        let p = &self.params;
        let (front, back) = (p.truncation() + p.max_carve_distance, p.truncation());
        let block = p.voxel_size * BLOCK_SIDE as f64;
        let pitch = 1.0 / image.per_pitch;
        let mut touched = vec![false; self.block_count()];
        for tile_row in (0..image.rows).step_by(TILE) {
            for tile_col in (0..image.cols).step_by(TILE) {
                let (near, far) = image.tiles[(tile_row / TILE) * image.tile_cols + tile_col / TILE];
                if !near.is_finite() {
                    continue;
                }
                let (near, far) = (near as f64, far as f64);
                let u = [0, 1].map(|k| image.origin[0] + (tile_col + k * TILE) as f64 * pitch);
                let v = [0, 1].map(|k| image.origin[1] + (tile_row + k * TILE) as f64 * pitch);
                let (start, end) = ((near - front).max(NEAR), far + back);
                let mut z0 = start;
                while z0 < end {
                    let z1 = (z0 + block).min(end);
                    let (lo, hi) = slab_blocks(camera_pose, u, v, [z0, z1], block);
                    for bz in lo[2]..=hi[2] {
                        for by in lo[1]..=hi[1] {
                            for bx in lo[0]..=hi[0] {
                                self.touch([bx, by, bz], &mut touched);
                            }
                        }
                    }
                    z0 = z1;
                }
            }
        }
        touched
    }

    /// Allocates block `b` if the volume admits it and marks its slot in `touched`.
    #[inline]
    fn touch(&mut self, b: VoxelIndex, touched: &mut Vec<bool>) {
        if !self.admits_block(b) {
            return;
        }
        let slot = self.allocate(b);
        if slot >= touched.len() {
            touched.resize(slot + 1, false);
        }
        touched[slot] = true;
    }

    /// Updates the `touched` blocks from `image` on `params.threads` threads; returns the
    /// number of voxel updates.
    fn update_blocks(&mut self, image: &RangeImage, camera_pose: &Pose, touched: &[bool]) -> usize {
        let params = self.params;
        let to_camera = camera_pose.inverse();
        let kernel = Kernel {
            image,
            rotation: *to_camera.rotation.to_rotation_matrix().matrix(),
            translation: to_camera.translation.vector,
            voxel_size: params.voxel_size,
            truncation: params.truncation(),
            reach: params.truncation() + params.max_carve_distance,
            gate: (params.depth_edge_truncations * params.truncation()) as f32,
            params: &params,
        };
        let (keys, blocks) = self.blocks_mut();
        let mut work: Vec<(VoxelIndex, &mut Block)> = keys
            .iter()
            .zip(blocks.iter_mut())
            .enumerate()
            .filter(|(slot, _)| touched.get(*slot).copied().unwrap_or(false))
            .map(|(_, (k, b))| (*k, b))
            .collect();
        let threads = match params.threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        }
        .min(work.len().div_ceil(CHUNK))
        .max(1);
        if threads == 1 {
            return work.iter_mut().map(|(k, b)| kernel.update_block(*k, b)).sum();
        }
        let chunks = Mutex::new(work.chunks_mut(CHUNK));
        std::thread::scope(|scope| {
            let workers: Vec<_> = (0..threads)
                .map(|_| {
                    scope.spawn(|| {
                        let mut updates = 0;
                        loop {
                            let next = chunks.lock().map(|mut c| c.next()).unwrap_or(None);
                            let Some(chunk) = next else {
                                return updates;
                            };
                            updates += chunk
                                .iter_mut()
                                .map(|(k, b)| kernel.update_block(*k, b))
                                .sum::<usize>();
                        }
                    })
                })
                .collect();
            workers
                .into_iter()
                .map(|w| w.join().expect("a block update panicked"))
                .sum()
        })
    }
}

/// The lowest and highest block (inclusive) of the world box around the part of the view
/// between tangent-plane coordinates `u` x `v` and optical depths `z` (blocks of `block` m).
fn slab_blocks(
    camera_pose: &Pose,
    u: [f64; 2],
    v: [f64; 2],
    z: [f64; 2],
    block: f64,
) -> (VoxelIndex, VoxelIndex) {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for z in z {
        for u in u {
            for v in v {
                let w = camera_pose * Point3::new(u * z, v * z, z);
                for k in 0..3 {
                    lo[k] = lo[k].min(w[k]);
                    hi[k] = hi[k].max(w[k]);
                }
            }
        }
    }
    let per_block = 1.0 / block;
    (
        lo.map(|c| (c * per_block).floor() as i32),
        hi.map(|c| (c * per_block).floor() as i32),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on the plane z = `z` over |x|, |y| <= 0.1 m, `step` apart.
    fn plane(z: f64, step: f64) -> Vec<Point3<f64>> {
        let n = (0.1 / step).round() as i32;
        (-n..=n)
            .flat_map(|i| (-n..=n).map(move |j| Point3::new(i as f64 * step, j as f64 * step, z)))
            .collect()
    }

    #[test]
    fn the_pitch_is_a_voxel_at_the_median_depth_or_the_points_spacing() {
        let points = plane(0.5, 0.002);
        let voxel = RangeImage::new(&points, &TsdfParams::default()).unwrap();
        assert!(
            (1.0 / voxel.per_pitch - 0.008).abs() < 1e-9,
            "{}",
            1.0 / voxel.per_pitch
        );
        let spacing = TsdfParams {
            image_pitch: ImagePitch::PointSpacing,
            ..TsdfParams::default()
        };
        let full = RangeImage::new(&points, &spacing).unwrap();
        // 101 x 101 points over 0.4 x 0.4 tangent units: 0.00398 apart.
        assert!(
            (1.0 / full.per_pitch - 0.004).abs() < 1e-4,
            "{}",
            1.0 / full.per_pitch
        );
        // A pixel of a voxel holds about four of these points, one of the finer image one.
        assert!(
            voxel.observed() > 2400 && voxel.observed() < 2700,
            "{}",
            voxel.observed()
        );
        assert!(full.observed() > 9000, "{}", full.observed());
    }

    #[test]
    fn a_plane_seen_obliquely_gets_its_normal_and_incidence_weight_and_edges_weigh_least() {
        // The plane z = 0.5 + 0.5 x: normal (-0.447, 0, 0.894) away from the camera.
        let points: Vec<Point3<f64>> = plane(0.0, 0.002)
            .into_iter()
            .map(|p| Point3::new(p.x, p.y, 0.5 + 0.5 * p.x))
            .collect();
        let image = RangeImage::new(&points, &TsdfParams::default()).unwrap();
        let truth = Vector3::new(0.5, 0.0, -1.0).normalize();
        let centre = image.pixel_of(0.0, 0.0);
        let n = Vector3::from(image.normal[centre]).cast::<f64>();
        assert!(n.dot(&truth) > 0.9999, "{n:?}");
        // The ray to the centre pixel is the optical axis: cos of the incidence is n.z.
        assert!((image.weight[centre] as f64 - truth.z.abs()).abs() < 1e-3);
        // The first pixel holds the point (-0.1, -0.1), the corner of the cloud: an edge.
        assert!(image.depth[0].is_finite());
        assert_eq!(image.weight[0], MIN_INCIDENCE);
    }

    #[test]
    fn the_facing_pose_looks_at_the_points_from_their_origin() {
        let origin = Point3::new(0.3, -0.2, 1.0);
        let points = [Point3::new(0.3, 0.8, 1.0), Point3::new(0.31, 0.8, 1.01)];
        let pose = facing_pose(&origin, &points);
        let axis = pose.rotation * Vector3::z();
        assert!(axis.y > 0.9999, "{axis:?}");
        assert!((pose.translation.vector - origin.coords).norm() < 1e-12);
        let local = pose.inverse() * points[0];
        assert!(local.x.abs() < 0.01 && local.y.abs() < 0.01 && local.z > 0.99);
        // A proper rotation: x cross y = z.
        let (x, y) = (pose.rotation * Vector3::x(), pose.rotation * Vector3::y());
        assert!((x.cross(&y) - axis).norm() < 1e-12);
    }
}
