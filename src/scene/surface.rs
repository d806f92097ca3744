//! The object's surface: a triangle mesh extracted from the volume by naive surface nets
//! (Gibson, 1998), the table cut away and the largest connected part kept.
//!
//! Each cell of eight observed voxel centres whose distances change sign gets one vertex, the
//! mean of the zero crossings on its edges, then moved one Newton step along the volume's
//! gradient onto the zero level (the mean of crossings cuts corners on curved parts). Every
//! voxel edge with a sign change gets a quad across the four cells around it, facing from the
//! solid side to the free side. Cells with an unobserved corner get no vertex, so the surface
//! never closes over unknown space: behind the truncation band (distance about minus the
//! truncation, then unknown) no false surface appears. This is why the surface is written here
//! and not taken from `fast-surface-nets`: that crate meshes dense, padded chunks in which
//! every sample has a value, which has no place for "unknown", and its chunks' seams would
//! duplicate the vertices of a sparse volume's blocks.
//!
//! Cells are visited block by block, vertex numbers held in a dense array per block; the cell
//! layers that can only give triangles the table cut removes are never visited (see `Cut`),
//! at the default cut the table's solid underside.

use nalgebra::{Point3, Vector3};
use tracing::debug;

use super::tsdf::{block_of, Block, GridMap, TsdfVolume, Voxel, VoxelIndex, BLOCK_SIDE};
use super::SceneError;
use crate::mesh::Mesh;

/// How the surface is extracted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceParams {
    /// Height of the table top in the world frame, m. Default 0 (the cell's frame is on it).
    pub table_height: f64,
    /// Triangles with a vertex at or below `table_height + table_margin` are the table's and go.
    /// Default 0.006: the table's fused surface lies within about a millimetre of its plane,
    /// while the fillet the volume puts where the object meets the table reaches about one
    /// voxel and a half up it; the object loses its lowest 6 mm, below any jaw's reach anyway.
    pub table_margin: f64,
    /// Keep only the largest connected component (by triangle count). Default true: the
    /// object is the largest thing on the table once the table is gone; what else remains is
    /// table noise above the cut and fragments at the workspace's edge.
    pub largest_component: bool,
    /// Move each vertex one Newton step onto the distance's zero level. Default true.
    pub project_vertices: bool,
}

impl Default for SurfaceParams {
    fn default() -> Self {
        SurfaceParams {
            table_height: 0.0,
            table_margin: 0.006,
            largest_component: true,
            project_vertices: true,
        }
    }
}

impl SurfaceParams {
    fn check(&self) -> Result<(), SceneError> {
        if !(self.table_height.is_finite() && self.table_margin.is_finite() && self.table_margin >= 0.0) {
            return Err(SceneError::InvalidParameter {
                field: "table_height/table_margin",
                expected: "a finite height and a margin >= 0, m",
                got: format!("{} / {}", self.table_height, self.table_margin),
            });
        }
        Ok(())
    }
}

/// The extracted object surface, in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSurface {
    /// Vertices and outward-facing triangles.
    pub mesh: Mesh,
    /// Outward unit normal per vertex, from the volume's gradient (the triangles' own where the
    /// gradient is unknown).
    pub normals: Vec<Vector3<f64>>,
    /// Triangles meshed, before the table cut and the component filter. Cell layers lying
    /// wholly below the cut (all of whose triangles it would remove) are never meshed, so this
    /// counts the surface from about two voxels below the cut up: the object, and the table's
    /// top layer of cells when the cut is the default, not its solid underside.
    pub extracted_triangles: usize,
    /// Connected components left after the table cut.
    pub components: usize,
}

/// Extracts the object's surface from `volume`.
pub fn extract_surface(volume: &TsdfVolume, params: &SurfaceParams) -> Result<SceneSurface, SceneError> {
    extract(volume, params, true)
}

/// [`extract_surface`]; with `early_cut` false it also meshes the cells wholly below the table
/// cut, whose triangles the cut removes: the reference the early cut is checked against.
pub(super) fn extract(
    volume: &TsdfVolume,
    params: &SurfaceParams,
    early_cut: bool,
) -> Result<SceneSurface, SceneError> {
    params.check()?;
    let cut = Cut::new(volume, params, early_cut);
    let net = SurfaceNet::build(volume, &cut, params.project_vertices);
    let triangles = net.triangles(volume);
    let extracted = triangles.len();
    let above: Vec<[u32; 3]> = triangles
        .into_iter()
        .filter(|t| t.iter().all(|&i| net.above[i as usize]))
        .collect();
    let vertex_count = net.positions.len();
    let (kept, components) = if params.largest_component {
        largest_component(vertex_count, above)
    } else {
        let n = components_of(vertex_count, &above).1;
        (above, n)
    };
    if kept.is_empty() {
        return Err(SceneError::NoSurface {
            triangles: extracted,
            cut_height: cut.height,
        });
    }
    let mesh = compact(&net.positions, &kept);
    let normals = vertex_normals(volume, &mesh);
    debug!(
        extracted,
        kept = mesh.triangles.len(),
        vertices = mesh.vertices.len(),
        components,
        "surface: extracted"
    );
    Ok(SceneSurface {
        mesh,
        normals,
        extracted_triangles: extracted,
        components,
    })
}

/// Rounding allowance, m, in the bounds below that decide a vertex lies under the cut: far
/// above the vertex arithmetic's error, far below anything that moves a vertex.
const CUT_SLACK: f64 = 1e-9;

/// The table cut, and what of the table is never meshed.
///
/// A cell's vertex lies within the cell (whose lowest corner is voxel centre height `zc`, its
/// top `zc + h`), and the Newton step moves it at most one voxel `h`: so no vertex of a cell
/// layer with `zc + 2h` below the cut survives it. A quad spans one or two adjacent layers and
/// both its triangles use a vertex of its lowest layer, so skipping those layers (no vertex,
/// hence no quad touching them) loses only triangles the cut removes.
struct Cut {
    /// A triangle with a vertex at or below this height is the table's.
    height: f64,
    /// The lowest cell layer meshed (voxel z index of the cells' lowest corners).
    first_layer: i32,
    /// Whether a vertex more than a voxel below the cut before its Newton step skips the step:
    /// it stays below the cut whatever the step.
    skip_low_steps: bool,
}

impl Cut {
    fn new(volume: &TsdfVolume, params: &SurfaceParams, early: bool) -> Cut {
        let height = params.table_height + params.table_margin;
        let h = volume.voxel_size();
        // The lowest layer k with (k + 0.5) h + 2 h reaching the cut, less the slack.
        let first_layer = if early {
            ((height - CUT_SLACK) / h - 2.5).ceil() as i32
        } else {
            i32::MIN
        };
        Cut {
            height,
            first_layer,
            skip_low_steps: early,
        }
    }
}

/// The eight corners of a cell, as offsets from its lowest corner (bit 0: +x, 1: +y, 2: +z).
const CORNERS: [[i32; 3]; 8] = [
    [0, 0, 0],
    [1, 0, 0],
    [0, 1, 0],
    [1, 1, 0],
    [0, 0, 1],
    [1, 0, 1],
    [0, 1, 1],
    [1, 1, 1],
];

/// The twelve edges of a cell, as pairs of corner numbers.
const EDGES: [[usize; 2]; 12] = [
    [0, 1],
    [2, 3],
    [4, 5],
    [6, 7],
    [0, 2],
    [1, 3],
    [4, 6],
    [5, 7],
    [0, 4],
    [1, 5],
    [2, 6],
    [3, 7],
];

fn offset(g: VoxelIndex, o: [i32; 3]) -> VoxelIndex {
    [g[0] + o[0], g[1] + o[1], g[2] + o[2]]
}

const SIDE: usize = BLOCK_SIDE as usize;
/// A block and the one-voxel skin on its +x, +y, +z sides: every corner of its cells.
const HALO: usize = SIDE + 1;
const NO_VERTEX: u32 = u32::MAX;

/// What a voxel is to the surface, as bits that OR together over a cell's corners: the cell
/// straddles the surface exactly when the OR is `FREE | SOLID`.
const FREE: u8 = 1;
const SOLID: u8 = 2;
const UNOBSERVED: u8 = 4;

#[inline]
fn code(v: &Voxel, min_weight: f32) -> u8 {
    // Branch-free, so that a block's scan vectorises.
    let observed = (v.weight >= min_weight) as u8;
    let solid = (v.distance <= 0.0) as u8;
    observed * (FREE + solid) + (1 - observed) * UNOBSERVED
}

/// Per block slot, the OR of its voxels' codes: a block whose neighbourhood lacks either
/// observed sign holds no surface cell, and most of the volume is free space. Blocks wholly
/// below `first_layer` get 0: only blocks below a block read its code.
fn block_codes(volume: &TsdfVolume, first_layer: i32) -> Vec<u8> {
    let min_weight = volume.params().min_weight;
    let (keys, blocks) = volume.blocks();
    keys.iter()
        .zip(blocks)
        .map(|(key, block)| {
            if key[2] * BLOCK_SIDE + BLOCK_SIDE - 1 < first_layer {
                return 0;
            }
            block.voxels.iter().fold(0, |c, v| c | code(v, min_weight))
        })
        .collect()
}

/// A block and the one-voxel skin on its +x, +y, +z sides (every corner of its cells): each
/// voxel's code and fused distance, `HALO`^3 with x fastest.
struct Neighbourhood {
    codes: [u8; HALO * HALO * HALO],
    distances: [f32; HALO * HALO * HALO],
}

impl Neighbourhood {
    fn new() -> Neighbourhood {
        Neighbourhood {
            codes: [UNOBSERVED; HALO * HALO * HALO],
            distances: [0.0; HALO * HALO * HALO],
        }
    }

    /// Reads block `key`'s neighbourhood; false (and nothing read) when its blocks' codes show
    /// it holds no surface cell.
    fn read(&mut self, volume: &TsdfVolume, key: VoxelIndex, block_codes: &[u8]) -> bool {
        let (_, blocks) = volume.blocks();
        // The block itself and its seven neighbours on the + sides, by bits (x, y, z).
        let mut around: [Option<&Block>; 8] = [None; 8];
        let mut any = 0;
        for (n, slot) in around.iter_mut().enumerate() {
            let b = offset(key, CORNERS[n]);
            if let Some(s) = volume.slot(b) {
                *slot = Some(&blocks[s]);
                any |= block_codes[s];
            }
        }
        if any & (FREE | SOLID) != FREE | SOLID {
            return false;
        }
        let min_weight = volume.params().min_weight;
        for z in 0..HALO {
            for y in 0..HALO {
                for x in 0..HALO {
                    let n = (x / SIDE) | (y / SIDE) << 1 | (z / SIDE) << 2;
                    let i = x + HALO * (y + HALO * z);
                    let Some(block) = around[n] else {
                        self.codes[i] = UNOBSERVED;
                        continue;
                    };
                    let v = &block.voxels[x % SIDE + SIDE * (y % SIDE + SIDE * (z % SIDE))];
                    self.codes[i] = code(v, min_weight);
                    self.distances[i] = v.distance;
                }
            }
        }
        true
    }
}

/// Offsets of a cell's corners in a [`Neighbourhood`], in corner order.
const HALO_CORNERS: [usize; 8] = {
    let mut o = [0; 8];
    let mut k = 0;
    while k < 8 {
        o[k] = CORNERS[k][0] as usize + HALO * (CORNERS[k][1] as usize + HALO * CORNERS[k][2] as usize);
        k += 1;
    }
    o
};

/// The surface nets' vertices: one per cell whose corners are all observed and differ in sign.
struct SurfaceNet {
    positions: Vec<Point3<f64>>,
    /// Whether each vertex lies above the table cut.
    above: Vec<bool>,
    /// Each vertex's cell (its lowest corner voxel) and the cell's solid corners (bit per
    /// corner number).
    cells: Vec<(VoxelIndex, u8)>,
    /// Per block slot, where its cells' vertex numbers start in `ids` (`NO_VERTEX`: none).
    starts: Vec<u32>,
    /// `SIDE`^3 vertex numbers (or `NO_VERTEX`) per block with a vertex.
    ids: Vec<u32>,
}

impl SurfaceNet {
    /// Walks the volume's blocks (slot order, then z, y, x within each), one vertex per cell
    /// that straddles the surface in the layers `cut` meshes.
    fn build(volume: &TsdfVolume, cut: &Cut, project: bool) -> SurfaceNet {
        let (keys, _) = volume.blocks();
        let mut net = SurfaceNet {
            positions: Vec::new(),
            above: Vec::new(),
            cells: Vec::new(),
            starts: vec![NO_VERTEX; keys.len()],
            ids: Vec::new(),
        };
        let codes = block_codes(volume, cut.first_layer);
        let mut halo = Neighbourhood::new();
        for (slot, &key) in keys.iter().enumerate() {
            if key[2] * BLOCK_SIDE + BLOCK_SIDE - 1 < cut.first_layer || !halo.read(volume, key, &codes) {
                continue;
            }
            for z in 0..SIDE {
                if key[2] * BLOCK_SIDE + (z as i32) < cut.first_layer {
                    continue;
                }
                for y in 0..SIDE {
                    for x in 0..SIDE {
                        net.cell(volume, cut, project, (slot, key), [x, y, z], &halo);
                    }
                }
            }
        }
        net
    }

    /// Adds the vertex of the cell at `local` in block `key` (at `slot`), if it has one.
    fn cell(
        &mut self,
        volume: &TsdfVolume,
        cut: &Cut,
        project: bool,
        (slot, key): (usize, VoxelIndex),
        local: [usize; 3],
        halo: &Neighbourhood,
    ) {
        let base = local[0] + HALO * (local[1] + HALO * local[2]);
        if HALO_CORNERS.iter().fold(0, |c, o| c | halo.codes[base + o]) != FREE | SOLID {
            return;
        }
        let d = HALO_CORNERS.map(|o| halo.distances[base + o] as f64);
        let solid = (0..8).fold(0u8, |m, k| m | ((d[k] <= 0.0) as u8) << k);
        let cell = [0, 1, 2].map(|k| key[k] * BLOCK_SIDE + local[k] as i32);
        let h = volume.voxel_size();
        let centre = volume.voxel_centre(cell);
        let z = centre.z + crossing_mean_along(&d, 2) * h;
        let (p, above) = if cut.skip_low_steps && z + h < cut.height - CUT_SLACK {
            // Below the cut whatever its Newton step: its triangles go, and its height is all
            // that is worked out (it is never output).
            (Point3::new(centre.x, centre.y, z), false)
        } else {
            let p = centre + crossing_mean(&d) * h;
            let p = if project {
                projected(volume, p).unwrap_or(p)
            } else {
                p
            };
            (p, p.z > cut.height)
        };
        if self.starts[slot] == NO_VERTEX {
            self.starts[slot] = self.ids.len() as u32;
            self.ids.resize(self.ids.len() + SIDE * SIDE * SIDE, NO_VERTEX);
        }
        let id = self.positions.len() as u32;
        self.ids[self.starts[slot] as usize + local[0] + SIDE * (local[1] + SIDE * local[2])] = id;
        self.positions.push(p);
        self.above.push(above);
        self.cells.push((cell, solid));
    }

    /// The vertex number of `cell`, if it has a vertex.
    #[inline]
    fn id(&self, volume: &TsdfVolume, cell: VoxelIndex) -> Option<u32> {
        let (b, i) = block_of(cell);
        let start = self.starts[volume.slot(b)?];
        if start == NO_VERTEX {
            return None;
        }
        let id = self.ids[start as usize + i];
        (id != NO_VERTEX).then_some(id)
    }

    /// The quads across every voxel edge whose ends differ in sign, two triangles each, wound
    /// so that they face from the solid end to the free end. Each edge is the one from a
    /// vertex's cell's lowest corner along +x, +y or +z, with the three cells below it.
    fn triangles(&self, volume: &TsdfVolume) -> Vec<[u32; 3]> {
        let mut triangles = Vec::new();
        for (id, &(cell, solid)) in self.cells.iter().enumerate() {
            let here = solid & 1 != 0;
            let (block, i) = block_of(cell);
            let local = cell.map(|c| c.rem_euclid(BLOCK_SIDE));
            let start = self.starts[volume.slot(block).expect("a vertex's block is allocated")] as usize;
            // The vertex number of the cell at offset `o` (each <= 0) from `cell`: most lie in
            // its block, whose numbers are read without the block index.
            let near = |o: [i32; 3]| -> Option<u32> {
                if (0..3).all(|k| local[k] + o[k] >= 0) {
                    let j = i as i32 + o[0] + BLOCK_SIDE * (o[1] + BLOCK_SIDE * o[2]);
                    let id = self.ids[start + j as usize];
                    return (id != NO_VERTEX).then_some(id);
                }
                self.id(volume, offset(cell, o))
            };
            for k in 0..3 {
                // Corner 1 << k is the edge's far end.
                if ((solid >> (1 << k)) & 1 != 0) == here {
                    continue;
                }
                // The other two axes, cyclic after k, so that (a, b, k) is right-handed.
                let (a, b) = ((k + 1) % 3, (k + 2) % 3);
                let mut ea = [0; 3];
                ea[a] = 1;
                let mut eb = [0; 3];
                eb[b] = 1;
                let (Some(q0), Some(q1), Some(q3)) = (
                    near([-ea[0] - eb[0], -ea[1] - eb[1], -ea[2] - eb[2]]),
                    near(eb.map(|c| -c)),
                    near(ea.map(|c| -c)),
                ) else {
                    continue;
                };
                let q = [q0, q1, id as u32, q3];
                // Counter-clockwise about +k: facing +k, right when the solid end is `cell`.
                if here {
                    triangles.push([q[0], q[1], q[2]]);
                    triangles.push([q[0], q[2], q[3]]);
                } else {
                    triangles.push([q[0], q[2], q[1]]);
                    triangles.push([q[0], q[3], q[2]]);
                }
            }
        }
        triangles
    }
}

/// The mean of a cell's zero crossings on its edges, in voxels from its lowest corner, given
/// its corners' distances (whose signs differ).
fn crossing_mean(d: &[f64; 8]) -> Vector3<f64> {
    Vector3::from([0, 1, 2].map(|k| crossing_mean_along(d, k)))
}

/// Coordinate `k` of [`crossing_mean`].
fn crossing_mean_along(d: &[f64; 8], k: usize) -> f64 {
    let mut sum = 0.0;
    let mut crossings = 0;
    for [a, b] in EDGES {
        if (d[a] <= 0.0) != (d[b] <= 0.0) {
            let t = d[a] / (d[a] - d[b]);
            let (pa, pb) = (CORNERS[a][k] as f64, CORNERS[b][k] as f64);
            sum += pa + t * (pb - pa);
            crossings += 1;
        }
    }
    sum / crossings as f64
}

/// `p` moved one Newton step onto the zero level, when the volume gives a distance and a
/// gradient there and the step stays within a voxel (a longer one crosses truncated values).
fn projected(volume: &TsdfVolume, p: Point3<f64>) -> Option<Point3<f64>> {
    let d = volume.distance(&p)?;
    let g = volume.gradient(&p)?;
    let g2 = g.norm_squared();
    if g2 < 1e-6 {
        return None;
    }
    let step = g * (d / g2);
    (step.norm() <= volume.voxel_size()).then(|| p - step)
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let up = parent[parent[i as usize] as usize];
        parent[i as usize] = up;
        i = up;
    }
    i
}

/// Each triangle's component root and the number of components (vertices joined through
/// shared triangle corners).
fn components_of(vertex_count: usize, triangles: &[[u32; 3]]) -> (Vec<u32>, usize) {
    let mut parent: Vec<u32> = (0..vertex_count as u32).collect();
    for t in triangles {
        let r0 = find(&mut parent, t[0]);
        for &v in &t[1..] {
            let r = find(&mut parent, v);
            if r != r0 {
                parent[r as usize] = r0;
            }
        }
    }
    let roots: Vec<u32> = triangles.iter().map(|t| find(&mut parent, t[0])).collect();
    let mut distinct = roots.clone();
    distinct.sort_unstable();
    distinct.dedup();
    (roots, distinct.len())
}

/// The triangles of the largest component, and how many components there were.
fn largest_component(vertex_count: usize, triangles: Vec<[u32; 3]>) -> (Vec<[u32; 3]>, usize) {
    let (roots, count) = components_of(vertex_count, &triangles);
    let mut sizes: GridMap<u32, usize> = GridMap::default();
    for &r in &roots {
        *sizes.entry(r).or_default() += 1;
    }
    let Some(best) = sizes
        .iter()
        .max_by_key(|(r, n)| (**n, std::cmp::Reverse(**r)))
        .map(|(r, _)| *r)
    else {
        return (Vec::new(), 0);
    };
    let kept = triangles
        .into_iter()
        .zip(roots)
        .filter(|(_, r)| *r == best)
        .map(|(t, _)| t)
        .collect();
    (kept, count)
}

/// A mesh of the vertices `triangles` use, renumbered in order of first use.
fn compact(vertices: &[Point3<f64>], triangles: &[[u32; 3]]) -> Mesh {
    let mut index = vec![u32::MAX; vertices.len()];
    let mut mesh = Mesh::default();
    for t in triangles {
        let renumbered = t.map(|v| {
            if index[v as usize] == u32::MAX {
                index[v as usize] = mesh.vertices.len() as u32;
                mesh.vertices.push(vertices[v as usize]);
            }
            index[v as usize]
        });
        mesh.triangles.push(renumbered);
    }
    mesh
}

/// Unit outward normals from the volume's gradient; where that is unknown, the area-weighted
/// normals of the triangles around the vertex.
fn vertex_normals(volume: &TsdfVolume, mesh: &Mesh) -> Vec<Vector3<f64>> {
    let mut from_faces = vec![Vector3::zeros(); mesh.vertices.len()];
    for (i, t) in mesh.triangles.iter().enumerate() {
        let (n, area) = mesh.triangle_normal_area(i);
        for &v in t {
            from_faces[v as usize] += n * area;
        }
    }
    mesh.vertices
        .iter()
        .zip(from_faces)
        .map(|(p, faces)| {
            volume
                .normal(p)
                .map(|n| n.into_inner())
                .or_else(|| faces.try_normalize(1e-12))
                .unwrap_or_else(Vector3::z)
        })
        .collect()
}
