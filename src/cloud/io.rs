//! Reading point-cloud files (PLY, PCD, .npy) and writing PLY.
//!
//! The three formats are small enough to read by hand, which lets us accept every layout the
//! tools around us write (any scalar type, any field order, extra fields and elements) and give
//! errors that name the file and what was expected. Non-finite points are dropped on reading:
//! they are the "no return" markers of depth sensors, never geometry.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Point3, Vector3};

use super::scalar::Scalar;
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
    let bytes = std::fs::read(path).map_err(|source| CloudError::Io {
        path: path.to_path_buf(),
        action: "read",
        source,
    })?;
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
        "ply" => Ok(read_ply),
        "pcd" => Ok(read_pcd),
        "npy" => Ok(read_npy),
        _ => Err(CloudError::UnknownExtension {
            path: path.to_path_buf(),
            extension,
        }),
    }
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
// Shared helpers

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

// ---------------------------------------------------------------------------------------------
// PLY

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

fn read_ply(path: &Path, bytes: &[u8]) -> Result<RawCloud, CloudError> {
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

impl PlyValues<'_> {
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
    let bytes = std::fs::read(path).map_err(|source| CloudError::Io {
        path: path.to_path_buf(),
        action: "read",
        source,
    })?;
    let (lines, data_start) = split_header(&bytes, |l| l.trim() == "end_header")
        .ok_or_else(|| header_error(path, PLY, "no end_header line"))?;
    let (encoding, elements) = parse_ply_header(path, &lines)?;
    let vertex = elements
        .iter()
        .find(|e| e.name == "vertex")
        .ok_or_else(|| header_error(path, PLY, "no vertex element"))?;
    let slots = vertex_slots(path, vertex)?;
    let face = elements
        .iter()
        .find(|e| e.name == "face")
        .ok_or_else(|| header_error(path, PLY, "no face element: expected a mesh, found a point cloud"))?;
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
    let body = &bytes[data_start..];
    let mut values = match encoding {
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
    };
    // Every vertex and face takes at least one byte: cap preallocation by the file size.
    let mut mesh = PlyMesh {
        vertices: Vec::with_capacity(vertex.count.min(bytes.len())),
        faces: Vec::with_capacity(face.count.min(bytes.len())),
    };
    for element in &elements {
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
                            .then(|| slots.slot_of_property[property_index])
                            .flatten()
                            .filter(|&slot| slot < 3)
                        {
                            xyz[slot] = v;
                        }
                    }
                    PlyProperty::List { count, item } => {
                        let n = values.next(*count).map_err(|d| fail(name, d))?;
                        if n < 0.0 || n.fract() != 0.0 {
                            return Err(fail(name, format!("list length {n}: expected a whole number")));
                        }
                        let keep = is_face && property_index == index_list;
                        let mut corners = Vec::with_capacity(if keep { (n as usize).min(64) } else { 0 });
                        for _ in 0..n as usize {
                            let v = values.next(*item).map_err(|d| fail(name, d))?;
                            if keep {
                                if v < 0.0 || v.fract() != 0.0 || v > u32::MAX as f64 {
                                    return Err(fail(
                                        name,
                                        format!("vertex index {v}: expected a whole number >= 0"),
                                    ));
                                }
                                corners.push(v as u32);
                            }
                        }
                        if keep {
                            mesh.faces.push(corners);
                        }
                    }
                }
            }
            if is_vertex {
                mesh.vertices.push(Point3::from(xyz));
            }
        }
    }
    Ok(mesh)
}

// ---------------------------------------------------------------------------------------------
// PCD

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

fn read_pcd(path: &Path, bytes: &[u8]) -> Result<RawCloud, CloudError> {
    let err = |detail: String| header_error(path, PCD, detail);
    let is_data = |l: &str| {
        l.split_whitespace()
            .next()
            .is_some_and(|w| w.eq_ignore_ascii_case("DATA"))
    };
    let (lines, data_start) = split_header(bytes, is_data).ok_or_else(|| err("no DATA line".into()))?;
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
    let get = |key: &str| entries.get(key).ok_or_else(|| err(format!("no {key} line")));
    let names = get("FIELDS")?;
    let sizes = get("SIZE")?;
    let kinds = get("TYPE")?;
    let counts: Vec<String> = match entries.get("COUNT") {
        Some(c) => c.clone(),
        None => vec!["1".to_string(); names.len()],
    };
    for (key, list) in [("SIZE", sizes), ("TYPE", kinds), ("COUNT", &counts)] {
        if list.len() != names.len() {
            return Err(err(format!(
                "{key} has {} entries: expected one per field ({} FIELDS)",
                list.len(),
                names.len()
            )));
        }
    }
    let number = |key: &str, text: &str| -> Result<usize, CloudError> {
        text.parse()
            .map_err(|_| err(format!("{key} {text:?} is not a non-negative integer")))
    };
    let mut fields = Vec::with_capacity(names.len());
    let mut offset = 0usize;
    for i in 0..names.len() {
        let size = number("SIZE", &sizes[i])?;
        let scalar = pcd_scalar(&kinds[i], size).ok_or_else(|| {
            err(format!(
                "field {:?} has TYPE {} SIZE {size}: expected F 4/8, I or U 1/2/4/8",
                names[i], kinds[i]
            ))
        })?;
        let count = number("COUNT", &counts[i])?;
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
                err(format!(
                    "field {:?} has COUNT {count}: the point's size overflows",
                    names[i]
                ))
            })?;
    }
    let point_size = offset;
    let points = match entries.get("POINTS").and_then(|p| p.first()) {
        Some(p) => number("POINTS", p)?,
        None => {
            let dim = |key: &str| -> Result<usize, CloudError> {
                number(key, get(key)?.first().map(String::as_str).unwrap_or(""))
            };
            let (width, height) = (dim("WIDTH")?, dim("HEIGHT")?);
            width
                .checked_mul(height)
                .ok_or_else(|| err(format!("WIDTH {width} x HEIGHT {height} overflows")))?
        }
    };
    let encoding = get("DATA")?
        .first()
        .cloned()
        .unwrap_or_default()
        .to_ascii_lowercase();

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
    let mut cloud = RawCloud {
        points: Vec::with_capacity(points.min(bytes.len())),
        normals: normal.map(|_| Vec::new()),
    };
    let body = &bytes[data_start..];

    match encoding.as_str() {
        "binary" => {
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
            // PCL writes binary PCD in the host's byte order, little endian on every machine it
            // runs on.
            let value = |point: &[u8], field: usize| {
                let f = &fields[field];
                f.scalar.read(&point[f.offset..], false)
            };
            for point in body[..needed].chunks_exact(point_size.max(1)).take(points) {
                let p = coordinate.map(|f| value(point, f));
                cloud.push_if_finite(p, normal.map(|n| n.map(|f| value(point, f))));
            }
        }
        "ascii" => {
            // Value index of each field's first value on an ascii line.
            let mut first_value = Vec::with_capacity(fields.len());
            let mut values_per_point = 0;
            for f in &fields {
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
                let line_number = lines.len() + line_index + 1;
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
                                fields[field].name
                            ),
                        )
                    })
                };
                let p = [
                    value(coordinate[0])?,
                    value(coordinate[1])?,
                    value(coordinate[2])?,
                ];
                let n = match normal {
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
        }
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
            return Err(err(format!(
                "DATA {other:?}: expected ascii, binary or binary_compressed"
            )));
        }
    }
    Ok(cloud)
}

// ---------------------------------------------------------------------------------------------
// NPY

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

fn read_npy(path: &Path, bytes: &[u8]) -> Result<RawCloud, CloudError> {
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
    let header = String::from_utf8_lossy(header_bytes);
    let descr = npy_header_value(&header, "descr")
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
    let fortran_order = match npy_header_value(&header, "fortran_order") {
        Some("True") => true,
        Some("False") => false,
        other => return Err(err(format!("fortran_order {other:?}: expected True or False"))),
    };
    let shape_text = npy_header_value(&header, "shape").ok_or_else(|| err("no 'shape' in header".into()))?;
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
    let data = &bytes[header_start + header_len..];
    let size = scalar.size();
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
        let index = if fortran_order {
            column * rows + row
        } else {
            row * 3 + column
        };
        scalar.read(&data[index * size..], big_endian)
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

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn unknown_extension_and_missing_file() {
        let e = read_cloud(Path::new("/nonexistent/cloud.xyz")).unwrap_err();
        assert!(matches!(e, CloudError::UnknownExtension { .. }), "{e}");
        let e = read_cloud(Path::new("/nonexistent/cloud.ply")).unwrap_err();
        assert!(matches!(e, CloudError::Io { action: "read", .. }), "{e}");
    }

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
