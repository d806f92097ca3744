//! External object meshes: OBJ, STL (binary and ascii) and PLY (ascii and binary), scaled and
//! placed, so real scanned or CAD meshes can stand in for the library's objects.
//!
//! STL stores each triangle with its own three corners; the corners are merged by exact
//! coordinate (the same f32 bits), which restores the shared vertices the triangles had and so a
//! closed mesh where the original was closed. Triangles that collapse in the merge are dropped.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::Point3;

use super::{read_obj, Mesh, ObjError};
use crate::cloud::io::read_ply_mesh;
use crate::cloud::CloudError;
use crate::geometry::Pose;

/// What went wrong loading an external mesh.
#[derive(Debug, thiserror::Error)]
pub enum ExternalMeshError {
    /// The extension is none of the formats read here.
    #[error("{path}: unknown mesh file extension {extension:?}: expected .obj, .stl or .ply")]
    UnknownExtension {
        /// The file.
        path: PathBuf,
        /// Its extension, empty when it has none.
        extension: String,
    },
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The OBJ reader's error (it names the file and line).
    #[error(transparent)]
    Obj(#[from] ObjError),
    /// The PLY reader's error (it names the file and what was expected).
    #[error(transparent)]
    Ply(#[from] CloudError),
    /// The STL file is malformed.
    #[error("{path}: malformed STL: {detail}")]
    Stl {
        /// The file.
        path: PathBuf,
        /// What was found and what was expected.
        detail: String,
    },
    /// The scale factor cannot be used.
    #[error("{path}: scale {scale} is not usable: expected a finite number > 0 (a negative scale would turn the mesh inside out)")]
    BadScale {
        /// The file.
        path: PathBuf,
        /// The scale given.
        scale: f64,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("{path}: vertex {vertex} is not finite: {point:?}")]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// 0-based vertex index.
        vertex: usize,
        /// Its coordinates as read.
        point: Point3<f64>,
    },
    /// A face names a vertex the file does not have.
    #[error("{path}: face {face} refers to vertex {index}, but the file has {vertices} vertices")]
    IndexOutOfRange {
        /// The file.
        path: PathBuf,
        /// 0-based face index.
        face: usize,
        /// The vertex index it holds (0-based).
        index: u32,
        /// Number of vertices.
        vertices: usize,
    },
    /// A face has fewer than three corners.
    #[error("{path}: face {face} has {corners} corners: expected at least 3")]
    ShortFace {
        /// The file.
        path: PathBuf,
        /// 0-based face index.
        face: usize,
        /// Its number of corners.
        corners: usize,
    },
    /// The file holds no (non-degenerate) triangle.
    #[error("{path}: expected at least one triangle, found none")]
    NoTriangles {
        /// The file.
        path: PathBuf,
    },
}

/// Loads a mesh, choosing the format by extension (case-insensitive): `.obj`, `.stl` (binary or
/// ascii, told apart by the binary layout's exact size), `.ply` (a `vertex` and a `face`
/// element, ascii or binary). Every vertex is then scaled by `scale` (file units to metres,
/// e.g. 0.001 for millimetres) and moved by `pose`: `v' = pose * (scale * v)`.
///
/// Polygons are fan-triangulated; STL corners are merged into shared vertices. The triangles'
/// winding is kept as stored (outward for well-formed files).
pub fn load_mesh(path: &Path, scale: f64, pose: &Pose) -> Result<Mesh, ExternalMeshError> {
    if !scale.is_finite() || scale <= 0.0 {
        return Err(ExternalMeshError::BadScale {
            path: path.to_owned(),
            scale,
        });
    }
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let mut mesh = match extension.as_str() {
        "obj" => read_obj(path)?,
        "stl" => read_stl(path)?,
        "ply" => {
            let ply = read_ply_mesh(path)?;
            let mut mesh = Mesh {
                vertices: ply.vertices,
                triangles: Vec::with_capacity(ply.faces.len()),
            };
            for (face, corners) in ply.faces.iter().enumerate() {
                if corners.len() < 3 {
                    return Err(ExternalMeshError::ShortFace {
                        path: path.to_owned(),
                        face,
                        corners: corners.len(),
                    });
                }
                if let Some(&index) = corners.iter().find(|&&i| i as usize >= mesh.vertices.len()) {
                    return Err(ExternalMeshError::IndexOutOfRange {
                        path: path.to_owned(),
                        face,
                        index,
                        vertices: mesh.vertices.len(),
                    });
                }
                for w in 1..corners.len() - 1 {
                    mesh.triangles.push([corners[0], corners[w], corners[w + 1]]);
                }
            }
            mesh
        }
        _ => {
            return Err(ExternalMeshError::UnknownExtension {
                path: path.to_owned(),
                extension,
            })
        }
    };
    if let Some((vertex, point)) = mesh
        .vertices
        .iter()
        .enumerate()
        .find(|(_, p)| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(ExternalMeshError::NonFinite {
            path: path.to_owned(),
            vertex,
            point: *point,
        });
    }
    if mesh.triangles.is_empty() {
        return Err(ExternalMeshError::NoTriangles {
            path: path.to_owned(),
        });
    }
    for v in &mut mesh.vertices {
        *v = pose * Point3::from(v.coords * scale);
    }
    Ok(mesh)
}

/// Reads an STL file (binary or ascii) and merges its corners into shared vertices.
pub fn read_stl(path: &Path) -> Result<Mesh, ExternalMeshError> {
    let bytes = std::fs::read(path).map_err(|source| ExternalMeshError::Io {
        path: path.to_owned(),
        source,
    })?;
    let corners = if let Some(count) = binary_stl_count(&bytes) {
        binary_stl_corners(&bytes, count)
    } else if bytes.trim_ascii_start().starts_with(b"solid") {
        ascii_stl_corners(path, &bytes)?
    } else {
        let detail = if bytes.len() < 84 {
            format!("{} bytes: too short for the binary layout (84-byte header) and does not start with \"solid\"", bytes.len())
        } else {
            let count = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
            format!(
                "binary header says {count} triangles, which needs {} bytes, but the file has {}; \
                 and it does not start with \"solid\" (ascii)",
                84 + 50 * count,
                bytes.len()
            )
        };
        return Err(ExternalMeshError::Stl {
            path: path.to_owned(),
            detail,
        });
    };
    Ok(merge_corners(&corners))
}

/// The triangle count when `bytes` has exactly the binary layout's size (80-byte header, u32
/// count, 50 bytes per triangle). An ascii file matching it by chance is vanishingly unlikely,
/// while binary files whose header starts with "solid" are common: size decides.
fn binary_stl_count(bytes: &[u8]) -> Option<usize> {
    let count = u32::from_le_bytes(bytes.get(80..84)?.try_into().ok()?) as usize;
    (bytes.len() as u64 == 84 + 50 * count as u64).then_some(count)
}

fn binary_stl_corners(bytes: &[u8], count: usize) -> Vec<[f32; 3]> {
    let mut corners = Vec::with_capacity(3 * count);
    for t in 0..count {
        // Each record: normal (3 f32, ignored: the winding says the side), 3 corners, u16.
        let record = &bytes[84 + 50 * t..84 + 50 * (t + 1)];
        for c in 0..3 {
            let at = 12 + 12 * c;
            let f = |k: usize| {
                let o = at + 4 * k;
                f32::from_le_bytes([record[o], record[o + 1], record[o + 2], record[o + 3]])
            };
            corners.push([f(0), f(1), f(2)]);
        }
    }
    corners
}

fn ascii_stl_corners(path: &Path, bytes: &[u8]) -> Result<Vec<[f32; 3]>, ExternalMeshError> {
    let fail = |line: usize, detail: String| ExternalMeshError::Stl {
        path: path.to_owned(),
        detail: format!("line {line}: {detail}"),
    };
    let text = std::str::from_utf8(bytes).map_err(|e| ExternalMeshError::Stl {
        path: path.to_owned(),
        detail: format!("starts with \"solid\" but is not ascii text ({e}), nor the binary layout's size"),
    })?;
    let mut corners = Vec::new();
    let mut in_loop: Option<(usize, usize)> = None; // (line of `outer loop`, corners so far)
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let words: Vec<&str> = raw.split_whitespace().collect();
        match words.as_slice() {
            ["outer", "loop"] => in_loop = Some((line, 0)),
            ["vertex", rest @ ..] => {
                let Some((_, n)) = in_loop.as_mut() else {
                    return Err(fail(line, "vertex outside an `outer loop`".into()));
                };
                if rest.len() != 3 {
                    return Err(fail(
                        line,
                        format!("vertex needs 3 coordinates, found {}", rest.len()),
                    ));
                }
                let mut xyz = [0f32; 3];
                for (c, w) in xyz.iter_mut().zip(rest) {
                    *c = w
                        .parse::<f32>()
                        .map_err(|_| fail(line, format!("expected a number, got `{w}`")))?;
                }
                corners.push(xyz);
                *n += 1;
            }
            ["endloop"] => match in_loop.take() {
                Some((_, 3)) => {}
                Some((start, n)) => {
                    return Err(fail(start, format!("facet loop has {n} vertices: expected 3")));
                }
                None => return Err(fail(line, "`endloop` without `outer loop`".into())),
            },
            _ => {}
        }
    }
    if let Some((start, _)) = in_loop {
        return Err(fail(start, "`outer loop` never closed by `endloop`".into()));
    }
    Ok(corners)
}

/// Turns triangle corners (three per triangle) into a mesh with shared vertices: corners with
/// the same f32 coordinates become one vertex; triangles left with a repeated vertex go.
fn merge_corners(corners: &[[f32; 3]]) -> Mesh {
    let mut index: HashMap<[u32; 3], u32> = HashMap::with_capacity(corners.len() / 2);
    let mut mesh = Mesh::default();
    let mut ids = Vec::with_capacity(corners.len());
    for c in corners {
        // +0.0 and -0.0 are the same point: compare them as one.
        let key = c.map(|v| if v == 0.0 { 0u32 } else { v.to_bits() });
        let id = *index.entry(key).or_insert_with(|| {
            mesh.vertices
                .push(Point3::new(c[0] as f64, c[1] as f64, c[2] as f64));
            (mesh.vertices.len() - 1) as u32
        });
        ids.push(id);
    }
    for t in ids.chunks_exact(3) {
        if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
            mesh.triangles.push([t[0], t[1], t[2]]);
        }
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merging_shares_equal_corners_and_drops_collapsed_triangles() {
        let corners = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, -0.0],
            [1.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 0.0, 0.0],
        ];
        let m = merge_corners(&corners);
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [1, 3, 2]]);
    }

    #[test]
    fn stl_that_is_neither_layout_says_why() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("odd.stl");
        std::fs::write(&p, vec![7u8; 200]).unwrap();
        let e = read_stl(&p).unwrap_err().to_string();
        assert!(
            e.contains("odd.stl") && e.contains("needs") && e.contains("solid"),
            "{e}"
        );
        std::fs::write(
            &p,
            "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\n",
        )
        .unwrap();
        let e = read_stl(&p).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("expected 3"), "{e}");
    }
}
