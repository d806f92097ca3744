//! PCD (the Point Cloud Library's format): a keyword header in any order, then ascii or binary
//! points; x, y, z and, when all three are there, normal_x, normal_y, normal_z.

use std::collections::HashMap;
use std::path::Path;

use super::{data_error, header_error, split_header, RawCloud};
use crate::cloud::scalar::Scalar;
use crate::cloud::CloudError;

const PCD: &str = "PCD";

fn pcd_scalar(kind: &str, size: usize) -> Option<Scalar> {
    Some(match (kind.to_ascii_uppercase().as_str(), size) {
        ("F", 4) => Scalar::F32,
        ("F", 8) => Scalar::F64,
        ("I", 1) => Scalar::I8,
        ("I", 2) => Scalar::I16,
        ("I", 4) => Scalar::I32,
        ("I", 8) => Scalar::I64,
        ("U", 1) => Scalar::U8,
        ("U", 2) => Scalar::U16,
        ("U", 4) => Scalar::U32,
        ("U", 8) => Scalar::U64,
        _ => return None,
    })
}

/// One PCD field: its name, type, number of values and byte offset in a binary point.
struct PcdField {
    name: String,
    scalar: Scalar,
    count: usize,
    offset: usize,
}

/// Reads a PCD cloud: header, fields, then the ascii or binary body (binary_compressed is
/// refused with a hint).
pub(super) fn read_pcd(path: &Path, bytes: &[u8]) -> Result<RawCloud, CloudError> {
    let header = PcdHeader::parse(path, bytes)?;
    let (fields, point_size) = header.fields()?;
    let points = header.points()?;
    let encoding = header.encoding()?;
    let layout = PcdLayout::new(path, fields, point_size, points)?;
    let mut cloud = RawCloud {
        points: Vec::with_capacity(points.min(bytes.len())),
        normals: layout.normal.map(|_| Vec::new()),
    };
    let body = &bytes[header.data_start..];
    match encoding.as_str() {
        "binary" => read_pcd_binary(path, body, &layout, &mut cloud)?,
        "ascii" => read_pcd_ascii(path, body, header.lines, &layout, &mut cloud)?,
        "binary_compressed" => {
            return Err(CloudError::UnsupportedEncoding {
                path: path.to_path_buf(),
                format: PCD,
                encoding,
                hint: "binary_compressed (LZF) PCD is unsupported; re-save the file as binary or ascii, \
                       e.g. with pcl_convert_pcd_ascii_binary IN OUT 1",
            })
        }
        other => {
            return Err(header.err(format!(
                "DATA {other:?}: expected ascii, binary or binary_compressed"
            )));
        }
    }
    Ok(cloud)
}

/// A PCD header: each keyword line's words (the last line of a keyword wins), by keyword.
struct PcdHeader<'a> {
    path: &'a Path,
    entries: HashMap<String, Vec<String>>,
    /// Header lines, the DATA line included: ascii line numbers count from here.
    lines: usize,
    data_start: usize,
}

impl<'a> PcdHeader<'a> {
    /// Splits off the header (up to the DATA line) and files its lines by keyword.
    fn parse(path: &'a Path, bytes: &[u8]) -> Result<PcdHeader<'a>, CloudError> {
        let is_data = |l: &str| {
            l.split_whitespace()
                .next()
                .is_some_and(|w| w.eq_ignore_ascii_case("DATA"))
        };
        let (lines, data_start) =
            split_header(bytes, is_data).ok_or_else(|| header_error(path, PCD, "no DATA line"))?;
        let mut entries: HashMap<String, Vec<String>> = HashMap::new();
        for line in &lines {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let mut words = line.split_whitespace();
            let key = words.next().unwrap_or_default().to_ascii_uppercase();
            entries.insert(key, words.map(str::to_string).collect());
        }
        Ok(PcdHeader {
            path,
            entries,
            lines: lines.len(),
            data_start,
        })
    }

    fn err(&self, detail: String) -> CloudError {
        header_error(self.path, PCD, detail)
    }

    /// The words of the `key` line, which must be there.
    fn get(&self, key: &str) -> Result<&Vec<String>, CloudError> {
        self.entries
            .get(key)
            .ok_or_else(|| self.err(format!("no {key} line")))
    }

    fn number(&self, key: &str, text: &str) -> Result<usize, CloudError> {
        text.parse()
            .map_err(|_| self.err(format!("{key} {text:?} is not a non-negative integer")))
    }

    /// The fields with their byte offsets in a binary point, and the point's size in bytes.
    fn fields(&self) -> Result<(Vec<PcdField>, usize), CloudError> {
        let names = self.get("FIELDS")?;
        let sizes = self.get("SIZE")?;
        let kinds = self.get("TYPE")?;
        let counts: Vec<String> = match self.entries.get("COUNT") {
            Some(c) => c.clone(),
            None => vec!["1".to_string(); names.len()],
        };
        for (key, list) in [("SIZE", sizes), ("TYPE", kinds), ("COUNT", &counts)] {
            if list.len() != names.len() {
                return Err(self.err(format!(
                    "{key} has {} entries: expected one per field ({} FIELDS)",
                    list.len(),
                    names.len()
                )));
            }
        }
        let mut fields = Vec::with_capacity(names.len());
        let mut offset = 0usize;
        for i in 0..names.len() {
            let size = self.number("SIZE", &sizes[i])?;
            let scalar = pcd_scalar(&kinds[i], size).ok_or_else(|| {
                self.err(format!(
                    "field {:?} has TYPE {} SIZE {size}: expected F 4/8, I or U 1/2/4/8",
                    names[i], kinds[i]
                ))
            })?;
            let count = self.number("COUNT", &counts[i])?;
            fields.push(PcdField {
                name: names[i].clone(),
                scalar,
                count,
                offset,
            });
            offset = size
                .checked_mul(count)
                .and_then(|bytes| offset.checked_add(bytes))
                .ok_or_else(|| {
                    self.err(format!(
                        "field {:?} has COUNT {count}: the point's size overflows",
                        names[i]
                    ))
                })?;
        }
        Ok((fields, offset))
    }

    /// The number of points: POINTS, or WIDTH x HEIGHT without it.
    fn points(&self) -> Result<usize, CloudError> {
        match self.entries.get("POINTS").and_then(|p| p.first()) {
            Some(p) => self.number("POINTS", p),
            None => {
                let dim = |key: &str| -> Result<usize, CloudError> {
                    self.number(key, self.get(key)?.first().map(String::as_str).unwrap_or(""))
                };
                let (width, height) = (dim("WIDTH")?, dim("HEIGHT")?);
                width
                    .checked_mul(height)
                    .ok_or_else(|| self.err(format!("WIDTH {width} x HEIGHT {height} overflows")))
            }
        }
    }

    /// The DATA line's encoding, lower case.
    fn encoding(&self) -> Result<String, CloudError> {
        Ok(self
            .get("DATA")?
            .first()
            .cloned()
            .unwrap_or_default()
            .to_ascii_lowercase())
    }
}

/// The fields, the number of points, and which fields hold the coordinates and normals.
struct PcdLayout {
    fields: Vec<PcdField>,
    point_size: usize,
    points: usize,
    /// The fields of x, y, z.
    coordinate: [usize; 3],
    /// The fields of normal_x, normal_y, normal_z, when all three are there.
    normal: Option<[usize; 3]>,
}

impl PcdLayout {
    /// Finds x, y, z (each must be there, with at least one value) and the normal's fields.
    fn new(path: &Path, fields: Vec<PcdField>, point_size: usize, points: usize) -> Result<Self, CloudError> {
        let find = |name: &str| fields.iter().position(|f| f.name == name && f.count > 0);
        let mut coordinate = [0usize; 3];
        for (slot, name) in ["x", "y", "z"].into_iter().enumerate() {
            coordinate[slot] = find(name).ok_or_else(|| CloudError::MissingFileField {
                path: path.to_path_buf(),
                format: PCD,
                field: name.to_string(),
            })?;
        }
        let normal = match (find("normal_x"), find("normal_y"), find("normal_z")) {
            (Some(a), Some(b), Some(c)) => Some([a, b, c]),
            _ => None,
        };
        Ok(PcdLayout {
            fields,
            point_size,
            points,
            coordinate,
            normal,
        })
    }
}

fn read_pcd_binary(
    path: &Path,
    body: &[u8],
    layout: &PcdLayout,
    cloud: &mut RawCloud,
) -> Result<(), CloudError> {
    let (points, point_size) = (layout.points, layout.point_size);
    let needed = points.saturating_mul(point_size);
    if body.len() < needed {
        return Err(data_error(
            path,
            PCD,
            format!(
                "binary data has {} bytes: expected {points} points x {point_size} bytes = {needed}",
                body.len()
            ),
        ));
    }
    // PCL writes binary PCD in the host's byte order, little endian on every machine it runs
    // on.
    let value = |point: &[u8], field: usize| {
        let f = &layout.fields[field];
        f.scalar.read(&point[f.offset..], false)
    };
    for point in body[..needed].chunks_exact(point_size.max(1)).take(points) {
        let p = layout.coordinate.map(|f| value(point, f));
        cloud.push_if_finite(p, layout.normal.map(|n| n.map(|f| value(point, f))));
    }
    Ok(())
}

/// Reads an ascii body, one point a non-empty line; `header_lines` numbers its lines in errors.
fn read_pcd_ascii(
    path: &Path,
    body: &[u8],
    header_lines: usize,
    layout: &PcdLayout,
    cloud: &mut RawCloud,
) -> Result<(), CloudError> {
    let points = layout.points;
    // Value index of each field's first value on an ascii line.
    let mut first_value = Vec::with_capacity(layout.fields.len());
    let mut values_per_point = 0;
    for f in &layout.fields {
        first_value.push(values_per_point);
        values_per_point += f.count;
    }
    let text = std::str::from_utf8(body)
        .map_err(|e| data_error(path, PCD, format!("ascii data is not text: {e}")))?;
    let mut read = 0usize;
    for (line_index, line) in text.lines().enumerate() {
        if read == points {
            break;
        }
        let tokens: Vec<&str> = line.split_whitespace().collect();
        if tokens.is_empty() {
            continue;
        }
        let line_number = header_lines + line_index + 1;
        if tokens.len() != values_per_point {
            return Err(data_error(
                path,
                PCD,
                format!(
                    "line {line_number} has {} values: expected {values_per_point} (one per FIELDS COUNT)",
                    tokens.len()
                ),
            ));
        }
        let value = |field: usize| -> Result<f64, CloudError> {
            let token = tokens[first_value[field]];
            token.parse::<f64>().map_err(|_| {
                data_error(
                    path,
                    PCD,
                    format!(
                        "line {line_number}, field {:?}: {token:?} is not a number",
                        layout.fields[field].name
                    ),
                )
            })
        };
        let c = layout.coordinate;
        let p = [value(c[0])?, value(c[1])?, value(c[2])?];
        let n = match layout.normal {
            Some(n) => Some([value(n[0])?, value(n[1])?, value(n[2])?]),
            None => None,
        };
        cloud.push_if_finite(p, n);
        read += 1;
    }
    if read < points {
        return Err(data_error(
            path,
            PCD,
            format!("ascii data has {read} points: expected POINTS {points}"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use nalgebra::{Point3, Vector3};

    use super::*;
    use crate::cloud::io::read_cloud;

    #[test]
    fn pcd_header_in_any_order_with_padding_fields() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("hand.pcd");
        let mut bytes =
            b"# .PCD v0.7\nVERSION 0.7\nTYPE U F I F\nFIELDS rgb z _ x\nCOUNT 1 1 2 1\nSIZE 4 8 2 4\n\
                          WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary\n"
                .to_vec();
        for (z, x) in [(3.0f64, 1.0f32), (f64::NAN, 2.0)] {
            bytes.extend_from_slice(&7u32.to_le_bytes());
            bytes.extend_from_slice(&z.to_le_bytes());
            bytes.extend_from_slice(&[0u8; 4]);
            bytes.extend_from_slice(&x.to_le_bytes());
        }
        std::fs::write(&path, &bytes).unwrap();
        let e = read_cloud(&path).unwrap_err();
        assert!(
            matches!(&e, CloudError::MissingFileField { field, .. } if field == "y"),
            "{e}"
        );

        let bytes = String::from_utf8_lossy(&bytes)
            .replace("FIELDS rgb z _ x", "FIELDS rgb z y x")
            .into_bytes();
        // Same layout, with the two-value padding field now named y: y takes its first value.
        let mut fixed = bytes.clone();
        let data_at = fixed.windows(12).position(|w| w == b"DATA binary\n").unwrap() + 12;
        fixed.truncate(data_at);
        for (z, y, x) in [(3.0f64, -5i16, 1.0f32), (f64::NAN, 0, 2.0)] {
            fixed.extend_from_slice(&7u32.to_le_bytes());
            fixed.extend_from_slice(&z.to_le_bytes());
            fixed.extend_from_slice(&y.to_le_bytes());
            fixed.extend_from_slice(&0i16.to_le_bytes());
            fixed.extend_from_slice(&x.to_le_bytes());
        }
        std::fs::write(&path, &fixed).unwrap();
        let cloud = read_cloud(&path).unwrap();
        assert_eq!(cloud.points, vec![Point3::new(1.0, -5.0, 3.0)]);
    }

    #[test]
    fn pcd_ascii_with_normals_and_wrong_value_count() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("n.pcd");
        let header = "VERSION .7\nFIELDS x y z normal_x normal_y normal_z curvature\nSIZE 4 4 4 4 4 4 4\n\
                      TYPE F F F F F F F\nCOUNT 1 1 1 1 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n\
                      POINTS 2\nDATA ascii\n";
        std::fs::write(&path, format!("{header}1 2 3 0 0 1 0.5\n4 5 6 1 0 0 0\n")).unwrap();
        let cloud = read_cloud(&path).unwrap();
        assert_eq!(
            cloud.points,
            vec![Point3::new(1.0, 2.0, 3.0), Point3::new(4.0, 5.0, 6.0)]
        );
        assert_eq!(cloud.normals, Some(vec![Vector3::z(), Vector3::x()]));

        std::fs::write(&path, format!("{header}1 2 3 0 0 1\n4 5 6 1 0 0 0\n")).unwrap();
        let e = read_cloud(&path).unwrap_err();
        assert!(e.to_string().contains("expected 7"), "{e}");
    }
}
