//! .npy (NumPy's array file): an N x 3 array of float32 or float64, either byte order, C or
//! Fortran order.

use std::path::Path;

use super::{data_error, header_error, RawCloud};
use crate::cloud::scalar::Scalar;
use crate::cloud::CloudError;

const NPY: &str = "NPY";

/// The value after `'key':` in a .npy header dictionary, up to the next top-level comma.
fn npy_header_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let start = header
        .find(&format!("'{key}'"))
        .or_else(|| header.find(&format!("\"{key}\"")))?;
    let rest = header[start + key.len() + 2..]
        .trim_start()
        .strip_prefix(':')?
        .trim_start();
    // Values are strings, booleans or tuples: a tuple ends at ')', anything else at ',' or '}'.
    let end = if rest.starts_with('(') {
        rest.find(')')? + 1
    } else {
        rest.find([',', '}']).unwrap_or(rest.len())
    };
    Some(rest[..end].trim())
}

/// Reads a .npy cloud: one point a row.
pub(super) fn read_npy(path: &Path, bytes: &[u8]) -> Result<RawCloud, CloudError> {
    let (header, data_start) = npy_header(path, bytes)?;
    let array = NpyArray::from_header(path, &header)?;
    let data = &bytes[data_start..];
    let size = array.scalar.size();
    let rows = array.rows;
    let needed = rows.saturating_mul(3 * size);
    if data.len() < needed {
        return Err(data_error(
            path,
            NPY,
            format!(
                "data has {} bytes: expected {rows} x 3 x {size} = {needed}",
                data.len()
            ),
        ));
    }
    let value = |row: usize, column: usize| {
        let index = if array.fortran_order {
            column * rows + row
        } else {
            row * 3 + column
        };
        array.scalar.read(&data[index * size..], array.big_endian)
    };
    let mut cloud = RawCloud {
        points: Vec::with_capacity(rows),
        normals: None,
    };
    for row in 0..rows {
        cloud.push_if_finite([value(row, 0), value(row, 1), value(row, 2)], None);
    }
    Ok(cloud)
}

/// The header dictionary's text after the magic and version, and where the data starts.
fn npy_header(path: &Path, bytes: &[u8]) -> Result<(String, usize), CloudError> {
    let err = |detail: String| header_error(path, NPY, detail);
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(err("no \\x93NUMPY magic: not a .npy file".into()));
    }
    let major = bytes[6];
    let (header_len, header_start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            let raw = bytes
                .get(8..12)
                .ok_or_else(|| err("file ends inside the header length".into()))?;
            (u32::from_le_bytes([raw[0], raw[1], raw[2], raw[3]]) as usize, 12)
        }
        v => return Err(err(format!("format version {v}: expected 1, 2 or 3"))),
    };
    let header_bytes = bytes
        .get(header_start..header_start + header_len)
        .ok_or_else(|| err("file ends inside the header".into()))?;
    let header = String::from_utf8_lossy(header_bytes).into_owned();
    Ok((header, header_start + header_len))
}

/// What the header dictionary says of the array: its element type and order, and its rows.
struct NpyArray {
    big_endian: bool,
    scalar: Scalar,
    fortran_order: bool,
    rows: usize,
}

impl NpyArray {
    /// Reads `descr`, `fortran_order` and `shape`, which must be a float type and (N, 3).
    fn from_header(path: &Path, header: &str) -> Result<NpyArray, CloudError> {
        let err = |detail: String| header_error(path, NPY, detail);
        let descr = npy_header_value(header, "descr")
            .ok_or_else(|| err(format!("no 'descr' in header {header:?}")))?
            .trim_matches(['\'', '"']);
        let (big_endian, scalar) = match descr {
            "<f4" => (false, Scalar::F32),
            "<f8" => (false, Scalar::F64),
            ">f4" => (true, Scalar::F32),
            ">f8" => (true, Scalar::F64),
            "=f4" => (cfg!(target_endian = "big"), Scalar::F32),
            "=f8" => (cfg!(target_endian = "big"), Scalar::F64),
            other => {
                return Err(err(format!(
                    "dtype {other:?}: expected float32 or float64 ('<f4', '>f4', '<f8', '>f8')"
                )))
            }
        };
        let fortran_order = match npy_header_value(header, "fortran_order") {
            Some("True") => true,
            Some("False") => false,
            other => return Err(err(format!("fortran_order {other:?}: expected True or False"))),
        };
        let shape_text =
            npy_header_value(header, "shape").ok_or_else(|| err("no 'shape' in header".into()))?;
        let shape: Vec<usize> = shape_text
            .trim_matches(['(', ')'])
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<usize>()
                    .map_err(|_| err(format!("shape {shape_text}: not a tuple of integers")))
            })
            .collect::<Result<_, _>>()?;
        let rows = match shape.as_slice() {
            [rows, 3] => *rows,
            _ => return Err(err(format!("shape {shape_text}: expected (N, 3)"))),
        };
        Ok(NpyArray {
            big_endian,
            scalar,
            fortran_order,
            rows,
        })
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Point3;

    use crate::cloud::io::read_cloud;

    #[test]
    fn npy_rejects_wrong_shape_and_dtype() {
        let dir = tempfile::tempdir().unwrap();
        let write = |name: &str, header: &str, data: &[u8]| {
            let mut dict = header.to_string();
            while !(10 + dict.len() + 1).is_multiple_of(64) {
                dict.push(' ');
            }
            dict.push('\n');
            let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
            bytes.extend_from_slice(&(dict.len() as u16).to_le_bytes());
            bytes.extend_from_slice(dict.as_bytes());
            bytes.extend_from_slice(data);
            let path = dir.path().join(name);
            std::fs::write(&path, bytes).unwrap();
            path
        };
        let e = read_cloud(&write(
            "a.npy",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 4), }",
            &[0; 32],
        ))
        .unwrap_err();
        assert!(e.to_string().contains("expected (N, 3)"), "{e}");
        let e = read_cloud(&write(
            "b.npy",
            "{'descr': '<i4', 'fortran_order': False, 'shape': (1, 3), }",
            &[0; 12],
        ))
        .unwrap_err();
        assert!(e.to_string().contains("float32 or float64"), "{e}");
        let data: Vec<u8> = [1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0]
            .iter()
            .flat_map(|v| v.to_be_bytes())
            .collect();
        let cloud = read_cloud(&write(
            "c.npy",
            "{'descr': '>f8', 'fortran_order': True, 'shape': (2, 3), }",
            &data,
        ))
        .unwrap();
        assert_eq!(
            cloud.points,
            vec![Point3::new(1.0, 3.0, 5.0), Point3::new(2.0, 4.0, 6.0)]
        );
    }
}
