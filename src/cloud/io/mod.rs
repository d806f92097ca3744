//! Reading point-cloud files (PLY, PCD, .npy) and writing PLY.
//!
//! The three formats are small enough to read by hand, which lets us accept every layout the
//! tools around us write (any scalar type, any field order, extra fields and elements) and give
//! errors that name the file and what was expected. Non-finite points are dropped on reading:
//! they are the "no return" markers of depth sensors, never geometry.
//!
//! One format a file: `ply` reads PLY clouds and meshes and writes PLY, `pcd` reads PCD, `npy`
//! reads .npy. This file picks the reader by extension and holds what they share.

mod npy;
mod pcd;
mod ply;

pub use ply::{read_ply_mesh, write_ply, PlyMesh};

use std::path::Path;

use nalgebra::{Point3, Vector3};

use super::CloudError;

/// Points read from a file, in the file's own frame and units, with the normals when the file
/// has them (PLY nx, ny, nz; PCD normal_x, normal_y, normal_z).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RawCloud {
    /// The finite points, in file order.
    pub points: Vec<Point3<f64>>,
    /// One normal per point, as stored (not re-normalised), when the file has normals.
    pub normals: Option<Vec<Vector3<f64>>>,
}

impl RawCloud {
    /// Appends a point (and its normal) unless a coordinate is NaN or infinite.
    fn push_if_finite(&mut self, p: [f64; 3], n: Option<[f64; 3]>) {
        let finite = |v: &[f64; 3]| v.iter().all(|c| c.is_finite());
        if !finite(&p) || n.as_ref().is_some_and(|n| !finite(n)) {
            return;
        }
        self.points.push(Point3::new(p[0], p[1], p[2]));
        if let (Some(normals), Some(n)) = (self.normals.as_mut(), n) {
            normals.push(Vector3::new(n[0], n[1], n[2]));
        }
    }
}

/// Reads a point cloud, choosing the format by extension (case-insensitive): `.ply` (ascii,
/// binary little or big endian), `.pcd` (ascii or binary), `.npy` (N x 3 float32 or float64).
///
/// Points with a non-finite coordinate (or non-finite normal) are dropped.
pub fn read_cloud(path: &Path) -> Result<RawCloud, CloudError> {
    // The extension first: an unknown one is refused without reading the file.
    parser_for(path)?;
    let bytes = read_bytes(path)?;
    parse_cloud(path, &bytes)
}

/// [`read_cloud`] on a file's bytes already in memory; `path` names it (its extension picks the
/// format, and errors name it).
pub fn parse_cloud(path: &Path, bytes: &[u8]) -> Result<RawCloud, CloudError> {
    parser_for(path)?(path, bytes)
}

/// A cloud format's parser: the file's name (for errors) and its bytes.
type CloudParser = fn(&Path, &[u8]) -> Result<RawCloud, CloudError>;

/// The parser for `path`'s extension (case-insensitive).
fn parser_for(path: &Path) -> Result<CloudParser, CloudError> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match extension.as_str() {
        "ply" => Ok(ply::read_ply),
        "pcd" => Ok(pcd::read_pcd),
        "npy" => Ok(npy::read_npy),
        _ => Err(CloudError::UnknownExtension {
            path: path.to_path_buf(),
            extension,
        }),
    }
}

// ---------------------------------------------------------------------------------------------
// Shared helpers

/// The whole file, or the error that names it.
fn read_bytes(path: &Path) -> Result<Vec<u8>, CloudError> {
    std::fs::read(path).map_err(|source| CloudError::Io {
        path: path.to_path_buf(),
        action: "read",
        source,
    })
}

/// Splits off the header: returns its lines (without line endings) up to and including the line
/// for which `is_last` holds, and the byte offset where the data starts.
fn split_header(bytes: &[u8], is_last: impl Fn(&str) -> bool) -> Option<(Vec<String>, usize)> {
    let mut lines = Vec::new();
    let mut start = 0;
    while start < bytes.len() {
        let end = bytes[start..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |i| start + i);
        let line = String::from_utf8_lossy(&bytes[start..end])
            .trim_end_matches('\r')
            .to_string();
        let data_start = (end + 1).min(bytes.len());
        let last = is_last(&line);
        lines.push(line);
        if last {
            return Some((lines, data_start));
        }
        start = data_start;
    }
    None
}

fn header_error(path: &Path, format: &'static str, detail: impl Into<String>) -> CloudError {
    CloudError::Header {
        path: path.to_path_buf(),
        format,
        detail: detail.into(),
    }
}

fn data_error(path: &Path, format: &'static str, detail: impl Into<String>) -> CloudError {
    CloudError::Data {
        path: path.to_path_buf(),
        format,
        detail: detail.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_extension_and_missing_file() {
        let e = read_cloud(Path::new("/nonexistent/cloud.xyz")).unwrap_err();
        assert!(matches!(e, CloudError::UnknownExtension { .. }), "{e}");
        let e = read_cloud(Path::new("/nonexistent/cloud.ply")).unwrap_err();
        assert!(matches!(e, CloudError::Io { action: "read", .. }), "{e}");
    }
}
