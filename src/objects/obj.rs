//! Wavefront OBJ reading and writing (geometry only: `v` and `f` records).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::Point3;

use super::Mesh;

/// What went wrong reading or writing an OBJ file.
#[derive(Debug, thiserror::Error)]
pub enum ObjError {
    /// The file could not be read or written.
    #[error("{path}: cannot read or write: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A `v` or `f` record that does not parse; `line` is 1-based.
    #[error("{path}: line {line}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What was expected and what was found.
        message: String,
    },
    /// The file holds no face.
    #[error("{path}: expected at least one face (`f` record), found none")]
    NoFaces {
        /// The file.
        path: PathBuf,
    },
}

/// Writes the mesh as `v x y z` and `f i j k` records (1-based indices), full f64 precision.
pub fn write_obj(mesh: &Mesh, path: &Path) -> Result<(), ObjError> {
    let mut text = String::with_capacity(32 * (mesh.vertices.len() + mesh.triangles.len()));
    text.push_str("# dagdiff mesh, metres\n");
    for v in &mesh.vertices {
        // `{}` prints the shortest text that reads back to the same f64.
        let _ = writeln!(text, "v {} {} {}", v.x, v.y, v.z);
    }
    for t in &mesh.triangles {
        let _ = writeln!(text, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    std::fs::write(path, text).map_err(|source| ObjError::Io {
        path: path.to_owned(),
        source,
    })
}

/// Reads the `v` and `f` records of an OBJ file. Faces may use the `i`, `i/t`, `i//n` and
/// `i/t/n` forms and negative (relative) indices; polygons are fan-triangulated from their
/// first vertex. Other records (vt, vn, o, g, s, usemtl, ...) are skipped.
pub fn read_obj(path: &Path) -> Result<Mesh, ObjError> {
    let text = std::fs::read_to_string(path).map_err(|source| ObjError::Io {
        path: path.to_owned(),
        source,
    })?;
    parse_obj(&text, path)
}

/// Parses OBJ text; `path` is only used in error messages.
pub fn parse_obj(text: &str, path: &Path) -> Result<Mesh, ObjError> {
    let mut mesh = Mesh::default();
    let mut faces: Vec<(usize, Vec<i64>)> = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let fail = |message: String| ObjError::Parse {
            path: path.to_owned(),
            line,
            message,
        };
        let content = raw.split('#').next().unwrap_or("");
        let mut fields = content.split_whitespace();
        match fields.next() {
            Some("v") => {
                let mut xyz = [0.0; 3];
                for (i, c) in xyz.iter_mut().enumerate() {
                    let f = fields
                        .next()
                        .ok_or_else(|| fail(format!("vertex needs 3 coordinates, found {i}")))?;
                    *c = f
                        .parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| fail(format!("expected a finite number, got `{f}`")))?;
                }
                mesh.vertices.push(Point3::from(xyz));
            }
            Some("f") => {
                let mut corners = Vec::new();
                for f in fields {
                    let index = f.split('/').next().unwrap_or("");
                    let i = index
                        .parse::<i64>()
                        .ok()
                        .filter(|&i| i != 0)
                        .ok_or_else(|| fail(format!("expected a non-zero vertex index, got `{f}`")))?;
                    // Negative indices count back from the vertices read so far.
                    let resolved = if i < 0 {
                        mesh.vertices.len() as i64 + i
                    } else {
                        i - 1
                    };
                    corners.push(resolved);
                }
                if corners.len() < 3 {
                    return Err(fail(format!(
                        "a face needs at least 3 vertices, found {}",
                        corners.len()
                    )));
                }
                faces.push((line, corners));
            }
            _ => {}
        }
    }
    if faces.is_empty() {
        return Err(ObjError::NoFaces {
            path: path.to_owned(),
        });
    }
    let count = mesh.vertices.len() as i64;
    for (line, corners) in faces {
        if let Some(bad) = corners.iter().find(|&&i| i < 0 || i >= count) {
            return Err(ObjError::Parse {
                path: path.to_owned(),
                line,
                message: format!(
                    "vertex index {} out of range: the file has {count} vertices",
                    bad + 1
                ),
            });
        }
        for w in 1..corners.len() - 1 {
            mesh.triangles
                .push([corners[0], corners[w], corners[w + 1]].map(|i| i as u32));
        }
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn round_trip_is_exact() {
        let m = Mesh::cuboid(Point3::new(0.1, -0.2, 0.3), Vector3::new(0.123456789, 0.2, 1e-3));
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("box.obj");
        write_obj(&m, &p).unwrap();
        assert_eq!(read_obj(&p).unwrap(), m);
    }

    #[test]
    fn index_forms_and_polygons() {
        let text = "# quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n\
                    f 1/1/1 2/1/1 3//1 4\nf -4 -3 -2\n";
        let m = parse_obj(text, Path::new("quad.obj")).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse_obj("v 0 0 0\nv 1 0 0\nf 1 2 5\n", Path::new("bad.obj")).unwrap_err();
        assert!(e.to_string().contains("bad.obj: line 3"), "{e}");
        let e = parse_obj("v 0 0 x\n", Path::new("bad.obj")).unwrap_err();
        assert!(
            e.to_string().contains("line 1") && e.to_string().contains("`x`"),
            "{e}"
        );
        let e = parse_obj("v 0 0 0\nf 1 1\n", Path::new("bad.obj")).unwrap_err();
        assert!(e.to_string().contains("at least 3"), "{e}");
        assert!(matches!(
            parse_obj("v 0 0 0\n", Path::new("e.obj")),
            Err(ObjError::NoFaces { .. })
        ));
    }
}
