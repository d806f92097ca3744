//! PLY: point clouds (the `vertex` element's x, y, z and nx, ny, nz), meshes (vertices and
//! `face` index lists), ascii or binary of either byte order; and writing clouds as PLY.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Point3, Vector3};

use super::{data_error, header_error, read_bytes, split_header, RawCloud};
use crate::cloud::scalar::Scalar;
use crate::cloud::CloudError;

const PLY: &str = "PLY";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PlyEncoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

#[derive(Debug)]
enum PlyProperty {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct PlyElement {
    name: String,
    count: usize,
    properties: Vec<(String, PlyProperty)>,
}

fn ply_scalar(name: &str) -> Option<Scalar> {
    Some(match name {
        "char" | "int8" => Scalar::I8,
        "uchar" | "uint8" => Scalar::U8,
        "short" | "int16" => Scalar::I16,
        "ushort" | "uint16" => Scalar::U16,
        "int" | "int32" => Scalar::I32,
        "uint" | "uint32" => Scalar::U32,
        "float" | "float32" => Scalar::F32,
        "double" | "float64" => Scalar::F64,
        _ => return None,
    })
}

fn parse_ply_header(path: &Path, lines: &[String]) -> Result<(PlyEncoding, Vec<PlyElement>), CloudError> {
    let err = |detail: String| header_error(path, PLY, detail);
    if lines.first().map(|l| l.trim()) != Some("ply") {
        return Err(err("first line is not \"ply\"".into()));
    }
    let mut encoding = None;
    let mut elements: Vec<PlyElement> = Vec::new();
    for (number, line) in lines.iter().enumerate().skip(1) {
        let words: Vec<&str> = line.split_whitespace().collect();
        let at = format!("line {}", number + 1);
        match words.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] | ["end_header"] => {}
            ["format", kind, _version] => {
                encoding = Some(match *kind {
                    "ascii" => PlyEncoding::Ascii,
                    "binary_little_endian" => PlyEncoding::BinaryLittleEndian,
                    "binary_big_endian" => PlyEncoding::BinaryBigEndian,
                    other => {
                        return Err(err(format!(
                        "{at}: format {other:?}: expected ascii, binary_little_endian or binary_big_endian"
                    )))
                    }
                })
            }
            ["element", name, count] => {
                let count = count
                    .parse()
                    .map_err(|_| err(format!("{at}: element {name:?} count {count:?} is not a number")))?;
                elements.push(PlyElement {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            ["property", rest @ ..] => {
                let element = elements
                    .last_mut()
                    .ok_or_else(|| err(format!("{at}: property before any element")))?;
                let unknown = |t: &str| err(format!("{at}: unknown property type {t:?}"));
                let (name, property) = match rest {
                    ["list", count, item, name] => {
                        let count = ply_scalar(count).ok_or_else(|| unknown(count))?;
                        let item = ply_scalar(item).ok_or_else(|| unknown(item))?;
                        if matches!(count, Scalar::F32 | Scalar::F64) {
                            return Err(err(format!("{at}: list {name:?} has a float count type")));
                        }
                        (name, PlyProperty::List { count, item })
                    }
                    [kind, name] => (
                        name,
                        PlyProperty::Scalar(ply_scalar(kind).ok_or_else(|| unknown(kind))?),
                    ),
                    _ => return Err(err(format!("{at}: cannot read property line {line:?}"))),
                };
                element.properties.push((name.to_string(), property));
            }
            _ => return Err(err(format!("{at}: unexpected header line {line:?}"))),
        }
    }
    let encoding = encoding.ok_or_else(|| err("no format line".into()))?;
    Ok((encoding, elements))
}

/// Where in a vertex's properties each coordinate (and normal component) lives.
struct VertexSlots {
    /// For each property of the vertex element, which of x, y, z, nx, ny, nz it fills (0..6).
    slot_of_property: Vec<Option<usize>>,
    has_normals: bool,
}

fn vertex_slots(path: &Path, vertex: &PlyElement) -> Result<VertexSlots, CloudError> {
    const NAMES: [&str; 6] = ["x", "y", "z", "nx", "ny", "nz"];
    let mut slot_of_property = Vec::with_capacity(vertex.properties.len());
    let mut found = [false; 6];
    for (name, property) in &vertex.properties {
        let slot = NAMES.iter().position(|n| n == name);
        if let Some(slot) = slot {
            if matches!(property, PlyProperty::List { .. }) {
                return Err(header_error(
                    path,
                    PLY,
                    format!("vertex property {name:?} is a list: expected a scalar"),
                ));
            }
            found[slot] = true;
        }
        slot_of_property.push(slot);
    }
    if let Some(missing) = (0..3).find(|&i| !found[i]) {
        return Err(CloudError::MissingFileField {
            path: path.to_path_buf(),
            format: PLY,
            field: NAMES[missing].to_string(),
        });
    }
    let has_normals = found[3..].iter().all(|&f| f);
    if !has_normals {
        // A partial normal (say nx alone) is no normal: ignore its components.
        for slot in slot_of_property.iter_mut() {
            if slot.is_some_and(|s| s >= 3) {
                *slot = None;
            }
        }
    }
    Ok(VertexSlots {
        slot_of_property,
        has_normals,
    })
}

/// Reads a PLY cloud: the `vertex` element's x, y, z (and nx, ny, nz when all three are there).
pub(super) fn read_ply(path: &Path, bytes: &[u8]) -> Result<RawCloud, CloudError> {
    let (lines, data_start) = split_header(bytes, |l| l.trim() == "end_header")
        .ok_or_else(|| header_error(path, PLY, "no end_header line"))?;
    let (encoding, elements) = parse_ply_header(path, &lines)?;
    let vertex_position = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| header_error(path, PLY, "no vertex element"))?;
    let slots = vertex_slots(path, &elements[vertex_position])?;
    let body = &bytes[data_start..];
    let mut cloud = RawCloud {
        // Every vertex takes at least one byte, so a header count larger than the file is a lie
        // that must not become an allocation.
        points: Vec::with_capacity(elements[vertex_position].count.min(bytes.len())),
        normals: slots.has_normals.then(Vec::new),
    };
    // Elements are stored in header order; those after the vertices need not be read at all.
    let needed = &elements[..=vertex_position];
    match encoding {
        PlyEncoding::Ascii => read_ply_ascii(path, body, needed, &slots, &mut cloud)?,
        PlyEncoding::BinaryLittleEndian => read_ply_binary(path, body, needed, &slots, false, &mut cloud)?,
        PlyEncoding::BinaryBigEndian => read_ply_binary(path, body, needed, &slots, true, &mut cloud)?,
    }
    Ok(cloud)
}

fn read_ply_binary(
    path: &Path,
    body: &[u8],
    elements: &[PlyElement],
    slots: &VertexSlots,
    big_endian: bool,
    cloud: &mut RawCloud,
) -> Result<(), CloudError> {
    let mut at = 0usize;
    let ends_early = |element: &PlyElement, index: usize| {
        data_error(
            path,
            PLY,
            format!(
                "file ends inside element {:?} number {index} of {}: expected {} entries",
                element.name, element.count, element.count
            ),
        )
    };
    for element in elements {
        let is_vertex = element.name == "vertex";
        let fixed_size: Option<usize> = element
            .properties
            .iter()
            .map(|(_, p)| match p {
                PlyProperty::Scalar(s) => Some(s.size()),
                PlyProperty::List { .. } => None,
            })
            .sum();
        if let (false, Some(row)) = (is_vertex, fixed_size) {
            // Skip a whole fixed-size element in one step.
            let total = row.checked_mul(element.count).filter(|&t| t <= body.len() - at);
            at += total.ok_or_else(|| ends_early(element, (body.len() - at) / row.max(1)))?;
            continue;
        }
        for index in 0..element.count {
            let mut values = [0.0f64; 6];
            for (property_index, (_, property)) in element.properties.iter().enumerate() {
                match property {
                    PlyProperty::Scalar(s) => {
                        let bytes = body
                            .get(at..at + s.size())
                            .ok_or_else(|| ends_early(element, index))?;
                        if let Some(slot) = is_vertex
                            .then(|| slots.slot_of_property[property_index])
                            .flatten()
                        {
                            values[slot] = s.read(bytes, big_endian);
                        }
                        at += s.size();
                    }
                    PlyProperty::List { count, item } => {
                        let bytes = body
                            .get(at..at + count.size())
                            .ok_or_else(|| ends_early(element, index))?;
                        let n = count.read(bytes, big_endian);
                        if n < 0.0 {
                            return Err(data_error(
                                path,
                                PLY,
                                format!("element {:?} number {index} has list length {n}", element.name),
                            ));
                        }
                        at = at
                            .saturating_add(count.size())
                            .saturating_add((n as usize).saturating_mul(item.size()));
                        if at > body.len() {
                            return Err(ends_early(element, index));
                        }
                    }
                }
            }
            if is_vertex {
                let normal = slots.has_normals.then(|| [values[3], values[4], values[5]]);
                cloud.push_if_finite([values[0], values[1], values[2]], normal);
            }
        }
    }
    Ok(())
}

fn read_ply_ascii(
    path: &Path,
    body: &[u8],
    elements: &[PlyElement],
    slots: &VertexSlots,
    cloud: &mut RawCloud,
) -> Result<(), CloudError> {
    let text = std::str::from_utf8(body)
        .map_err(|e| data_error(path, PLY, format!("ascii body is not text: {e}")))?;
    // PLY ascii separates values by whitespace; one element per line is customary but not
    // required, so read tokens.
    let mut tokens = text.split_ascii_whitespace();
    for element in elements {
        let is_vertex = element.name == "vertex";
        for index in 0..element.count {
            let mut next = |what: &str| -> Result<f64, CloudError> {
                let token = tokens.next().ok_or_else(|| {
                    data_error(
                        path,
                        PLY,
                        format!(
                            "file ends inside element {:?} number {index}: expected {} entries",
                            element.name, element.count
                        ),
                    )
                })?;
                token.parse::<f64>().map_err(|_| {
                    data_error(
                        path,
                        PLY,
                        format!(
                            "element {:?} number {index}, {what}: {token:?} is not a number",
                            element.name
                        ),
                    )
                })
            };
            let mut values = [0.0f64; 6];
            for (property_index, (name, property)) in element.properties.iter().enumerate() {
                match property {
                    PlyProperty::Scalar(_) => {
                        let v = next(name)?;
                        if let Some(slot) = is_vertex
                            .then(|| slots.slot_of_property[property_index])
                            .flatten()
                        {
                            values[slot] = v;
                        }
                    }
                    PlyProperty::List { .. } => {
                        let n = next(name)?;
                        if n < 0.0 || n.fract() != 0.0 {
                            return Err(data_error(
                                path,
                                PLY,
                                format!("element {:?} number {index} has list length {n}", element.name),
                            ));
                        }
                        for _ in 0..n as usize {
                            next(name)?;
                        }
                    }
                }
            }
            if is_vertex {
                let normal = slots.has_normals.then(|| [values[3], values[4], values[5]]);
                cloud.push_if_finite([values[0], values[1], values[2]], normal);
            }
        }
    }
    Ok(())
}

/// Writes points (and optionally one normal per point) as a PLY file with double-precision
/// properties x, y, z (nx, ny, nz), binary little endian when `binary`, ascii otherwise.
pub fn write_ply(
    path: &Path,
    points: &[Point3<f64>],
    normals: Option<&[Vector3<f64>]>,
    binary: bool,
) -> Result<(), CloudError> {
    if let Some(normals) = normals {
        if normals.len() != points.len() {
            return Err(CloudError::LengthMismatch {
                path: path.to_path_buf(),
                what: "normals",
                expected: points.len(),
                actual: normals.len(),
            });
        }
    }
    let mut header = String::from("ply\n");
    header += if binary {
        "format binary_little_endian 1.0\n"
    } else {
        "format ascii 1.0\n"
    };
    header += "comment written by dagdiff\n";
    // Writing into a String cannot fail.
    let _ = writeln!(header, "element vertex {}", points.len());
    let names: &[&str] = if normals.is_some() {
        &["x", "y", "z", "nx", "ny", "nz"]
    } else {
        &["x", "y", "z"]
    };
    for name in names {
        let _ = writeln!(header, "property double {name}");
    }
    header += "end_header\n";

    let mut out = header.into_bytes();
    for (i, p) in points.iter().enumerate() {
        let mut values = vec![p.x, p.y, p.z];
        if let Some(normals) = normals {
            values.extend_from_slice(normals[i].as_slice());
        }
        if binary {
            for v in values {
                out.extend_from_slice(&v.to_le_bytes());
            }
        } else {
            // `{:?}` prints the shortest text that parses back to the same f64.
            let line: Vec<String> = values.iter().map(|v| format!("{v:?}")).collect();
            out.extend_from_slice(line.join(" ").as_bytes());
            out.push(b'\n');
        }
    }
    std::fs::write(path, out).map_err(|source| CloudError::Io {
        path: path.to_path_buf(),
        action: "write",
        source,
    })
}

// ---------------------------------------------------------------------------------------------
// PLY meshes (vertices and faces), for loading external object meshes. Separate from the cloud
// reader above: a mesh keeps every vertex (face indices count them all) and reads the faces.

/// The vertices and faces of a PLY mesh, as stored.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlyMesh {
    /// Every vertex, in file order (none dropped: faces index them by position).
    pub vertices: Vec<Point3<f64>>,
    /// Each face's vertex indices (polygons of three or more corners, as stored).
    pub faces: Vec<Vec<u32>>,
}

/// Reads one value after another from a PLY body, ascii or binary.
enum PlyValues<'a> {
    Ascii(std::str::SplitAsciiWhitespace<'a>),
    Binary {
        body: &'a [u8],
        at: usize,
        big_endian: bool,
    },
}

impl<'a> PlyValues<'a> {
    /// The reader for a body in `encoding`; an ascii body must be text.
    fn of_body(path: &Path, body: &'a [u8], encoding: PlyEncoding) -> Result<PlyValues<'a>, CloudError> {
        Ok(match encoding {
            PlyEncoding::Ascii => PlyValues::Ascii(
                std::str::from_utf8(body)
                    .map_err(|e| data_error(path, PLY, format!("ascii body is not text: {e}")))?
                    .split_ascii_whitespace(),
            ),
            PlyEncoding::BinaryLittleEndian | PlyEncoding::BinaryBigEndian => PlyValues::Binary {
                body,
                at: 0,
                big_endian: encoding == PlyEncoding::BinaryBigEndian,
            },
        })
    }

    /// The next value, read as `scalar`; `Err` says what was wrong ("ends" or a bad token).
    fn next(&mut self, scalar: Scalar) -> Result<f64, String> {
        match self {
            PlyValues::Ascii(tokens) => {
                let token = tokens.next().ok_or_else(|| "the file ends".to_string())?;
                token
                    .parse::<f64>()
                    .map_err(|_| format!("{token:?} is not a number"))
            }
            PlyValues::Binary { body, at, big_endian } => {
                let bytes = body
                    .get(*at..*at + scalar.size())
                    .ok_or_else(|| "the file ends".to_string())?;
                *at += scalar.size();
                Ok(scalar.read(bytes, *big_endian))
            }
        }
    }
}

/// Reads a PLY mesh: the `vertex` element's x, y, z and the `face` element's `vertex_indices`
/// (or `vertex_index`) lists, ascii or binary of either byte order. Other elements and
/// properties are read past. Errors name the file and what was expected; indices are checked
/// to be whole, non-negative numbers here and to be in range by the caller.
pub fn read_ply_mesh(path: &Path) -> Result<PlyMesh, CloudError> {
    let bytes = read_bytes(path)?;
    let layout = MeshLayout::parse(path, &bytes)?;
    let mut values = PlyValues::of_body(path, &bytes[layout.data_start..], layout.encoding)?;
    // Every vertex and face takes at least one byte: cap preallocation by the file size.
    let mut mesh = PlyMesh {
        vertices: Vec::with_capacity(layout.vertex_count.min(bytes.len())),
        faces: Vec::with_capacity(layout.face_count.min(bytes.len())),
    };
    for element in &layout.elements {
        layout.read_element(path, element, &mut values, &mut mesh)?;
    }
    Ok(mesh)
}

/// What a mesh file's header says: the elements in body order, where the vertex coordinates
/// and the face index list are, and where the body starts.
struct MeshLayout {
    encoding: PlyEncoding,
    elements: Vec<PlyElement>,
    slots: VertexSlots,
    /// The position of the index list among the face element's properties.
    index_list: usize,
    vertex_count: usize,
    face_count: usize,
    data_start: usize,
}

impl MeshLayout {
    /// Reads the header and finds the vertex and face elements, or says which is missing.
    fn parse(path: &Path, bytes: &[u8]) -> Result<MeshLayout, CloudError> {
        let (lines, data_start) = split_header(bytes, |l| l.trim() == "end_header")
            .ok_or_else(|| header_error(path, PLY, "no end_header line"))?;
        let (encoding, elements) = parse_ply_header(path, &lines)?;
        let vertex = elements
            .iter()
            .find(|e| e.name == "vertex")
            .ok_or_else(|| header_error(path, PLY, "no vertex element"))?;
        let slots = vertex_slots(path, vertex)?;
        let face = elements.iter().find(|e| e.name == "face").ok_or_else(|| {
            header_error(path, PLY, "no face element: expected a mesh, found a point cloud")
        })?;
        let index_list = face
            .properties
            .iter()
            .position(|(name, p)| {
                matches!(p, PlyProperty::List { .. }) && (name == "vertex_indices" || name == "vertex_index")
            })
            .ok_or_else(|| {
                header_error(
                    path,
                    PLY,
                    "face element has no vertex_indices list: expected `property list <count> <index> vertex_indices`",
                )
            })?;
        let (vertex_count, face_count) = (vertex.count, face.count);
        Ok(MeshLayout {
            encoding,
            elements,
            slots,
            index_list,
            vertex_count,
            face_count,
            data_start,
        })
    }

    /// Reads every entry of `element`, keeping the vertices' x, y, z and the faces' index lists.
    fn read_element(
        &self,
        path: &Path,
        element: &PlyElement,
        values: &mut PlyValues<'_>,
        mesh: &mut PlyMesh,
    ) -> Result<(), CloudError> {
        let is_vertex = element.name == "vertex";
        let is_face = element.name == "face";
        for index in 0..element.count {
            let fail = |what: &str, detail: String| {
                data_error(
                    path,
                    PLY,
                    format!(
                        "element {:?} number {index} of {}, {what}: {detail}",
                        element.name, element.count
                    ),
                )
            };
            let mut xyz = [0.0f64; 3];
            for (property_index, (name, property)) in element.properties.iter().enumerate() {
                match property {
                    PlyProperty::Scalar(s) => {
                        let v = values.next(*s).map_err(|d| fail(name, d))?;
                        if let Some(slot) = is_vertex
                            .then(|| self.slots.slot_of_property[property_index])
                            .flatten()
                            .filter(|&slot| slot < 3)
                        {
                            xyz[slot] = v;
                        }
                    }
                    PlyProperty::List { count, item } => {
                        let keep = is_face && property_index == self.index_list;
                        let corners =
                            read_mesh_list(values, *count, *item, keep).map_err(|d| fail(name, d))?;
                        mesh.faces.extend(corners);
                    }
                }
            }
            if is_vertex {
                mesh.vertices.push(Point3::from(xyz));
            }
        }
        Ok(())
    }
}

/// Reads one list property; returns its values as vertex indices when `keep`, and reads past
/// them otherwise. `Err` says what was wrong, for the caller to place.
fn read_mesh_list(
    values: &mut PlyValues<'_>,
    count: Scalar,
    item: Scalar,
    keep: bool,
) -> Result<Option<Vec<u32>>, String> {
    let n = values.next(count)?;
    if n < 0.0 || n.fract() != 0.0 {
        return Err(format!("list length {n}: expected a whole number"));
    }
    let mut corners = Vec::with_capacity(if keep { (n as usize).min(64) } else { 0 });
    for _ in 0..n as usize {
        let v = values.next(item)?;
        if keep {
            if v < 0.0 || v.fract() != 0.0 || v > u32::MAX as f64 {
                return Err(format!("vertex index {v}: expected a whole number >= 0"));
            }
            corners.push(v as u32);
        }
    }
    Ok(keep.then_some(corners))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::io::read_cloud;

    fn sample_points() -> Vec<Point3<f64>> {
        vec![
            Point3::new(0.1, -0.2, 0.3),
            Point3::new(1e-9, 2.5, -7.125),
            Point3::new(0.0, 0.0, 1.0),
        ]
    }

    #[test]
    fn ply_round_trips_ascii_and_binary_with_normals() {
        let dir = tempfile::tempdir().unwrap();
        let points = sample_points();
        let normals: Vec<Vector3<f64>> = vec![Vector3::x(), Vector3::new(0.0, 0.6, 0.8), -Vector3::z()];
        for binary in [false, true] {
            let path = dir.path().join(format!("cloud_{binary}.ply"));
            write_ply(&path, &points, Some(&normals), binary).unwrap();
            let cloud = read_cloud(&path).unwrap();
            assert_eq!(cloud.points, points, "binary = {binary}");
            assert_eq!(cloud.normals.as_deref(), Some(normals.as_slice()));
        }
        let path = dir.path().join("plain.PLY");
        write_ply(&path, &points, None, false).unwrap();
        assert_eq!(
            read_cloud(&path).unwrap(),
            RawCloud {
                points,
                normals: None
            }
        );
    }

    #[test]
    fn write_ply_rejects_wrong_normal_count() {
        let dir = tempfile::tempdir().unwrap();
        let e = write_ply(
            &dir.path().join("a.ply"),
            &sample_points(),
            Some(&[Vector3::x()]),
            true,
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                CloudError::LengthMismatch {
                    expected: 3,
                    actual: 1,
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn ascii_ply_drops_non_finite_points_and_skips_lists_before_vertices() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("hand.ply");
        let text = "ply\r\nformat ascii 1.0\r\ncomment hand written\r\nelement face 2\r\n\
                    property list uchar int vertex_indices\r\nelement vertex 3\r\nproperty float y\r\n\
                    property uchar red\r\nproperty float x\r\nproperty float z\r\nend_header\r\n\
                    3 0 1 2\r\n4 0 1 2 0\r\n1 7 2 3\r\nnan 1 0 0\r\n-1 9 -2 -3\r\n";
        std::fs::write(&path, text).unwrap();
        let cloud = read_cloud(&path).unwrap();
        assert_eq!(
            cloud.points,
            vec![Point3::new(2.0, 1.0, 3.0), Point3::new(-2.0, -1.0, -3.0)]
        );
        assert_eq!(cloud.normals, None);
    }

    #[test]
    fn truncated_binary_ply_and_missing_z_are_reported() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("short.ply");
        let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n\
                          property float y\nproperty float z\nend_header\n"
            .to_vec();
        bytes.extend_from_slice(&[0u8; 12 + 4]);
        std::fs::write(&path, &bytes).unwrap();
        let e = read_cloud(&path).unwrap_err();
        assert!(
            matches!(e, CloudError::Data { .. }) && e.to_string().contains("vertex"),
            "{e}"
        );

        let path = dir.path().join("noz.ply");
        std::fs::write(
            &path,
            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
        )
        .unwrap();
        let e = read_cloud(&path).unwrap_err();
        assert!(
            matches!(&e, CloudError::MissingFileField { field, .. } if field == "z"),
            "{e}"
        );
    }
}
