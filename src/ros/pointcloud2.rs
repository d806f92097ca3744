//! sensor_msgs/PointCloud2 as serde structs (fields in .msg order, so CDR encodes them as ROS
//! does) and decoding its points from any field layout.

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::cloud::scalar::Scalar;
use crate::cloud::CloudError;

/// builtin_interfaces/Time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds since the epoch.
    pub sec: i32,
    /// Nanoseconds past `sec`, below 1e9.
    pub nanosec: u32,
}

/// std_msgs/Header.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time of the data.
    pub stamp: Time,
    /// Frame the data is in, e.g. camera1_depth_optical_frame.
    pub frame_id: String,
}

/// sensor_msgs/PointField: one named value (or `count` values) inside each point.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PointField {
    /// Field name, e.g. "x", "rgb", "intensity".
    pub name: String,
    /// Byte offset from the start of the point.
    pub offset: u32,
    /// One of the datatype constants `PointField::INT8` .. `PointField::FLOAT64`.
    pub datatype: u8,
    /// Number of consecutive values of this datatype.
    pub count: u32,
}

impl PointField {
    /// Signed 8-bit integer.
    pub const INT8: u8 = 1;
    /// Unsigned 8-bit integer.
    pub const UINT8: u8 = 2;
    /// Signed 16-bit integer.
    pub const INT16: u8 = 3;
    /// Unsigned 16-bit integer.
    pub const UINT16: u8 = 4;
    /// Signed 32-bit integer.
    pub const INT32: u8 = 5;
    /// Unsigned 32-bit integer.
    pub const UINT32: u8 = 6;
    /// IEEE 754 single precision.
    pub const FLOAT32: u8 = 7;
    /// IEEE 754 double precision.
    pub const FLOAT64: u8 = 8;

    /// A field of one value.
    pub fn new(name: &str, offset: u32, datatype: u8) -> Self {
        PointField {
            name: name.to_string(),
            offset,
            datatype,
            count: 1,
        }
    }

    /// The stored type of this field's datatype, `None` for a datatype outside 1..=8.
    fn scalar(&self) -> Option<Scalar> {
        Some(match self.datatype {
            Self::INT8 => Scalar::I8,
            Self::UINT8 => Scalar::U8,
            Self::INT16 => Scalar::I16,
            Self::UINT16 => Scalar::U16,
            Self::INT32 => Scalar::I32,
            Self::UINT32 => Scalar::U32,
            Self::FLOAT32 => Scalar::F32,
            Self::FLOAT64 => Scalar::F64,
            _ => return None,
        })
    }
}

/// sensor_msgs/PointCloud2: `height` rows of `width` points, each `point_step` bytes, rows
/// `row_step` bytes apart.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PointCloud2 {
    /// Stamp and frame of the cloud.
    pub header: Header,
    /// Number of rows: 1 for an unordered cloud, the image height for an organised one.
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// Layout of one point.
    pub fields: Vec<PointField>,
    /// Byte order of every value in `data`.
    pub is_bigendian: bool,
    /// Bytes from one point to the next within a row.
    pub point_step: u32,
    /// Bytes from one row to the next.
    pub row_step: u32,
    /// `height * row_step` bytes of points.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
    /// True when no point is invalid (NaN).
    pub is_dense: bool,
}

/// Where one coordinate lives in a point.
struct Coordinate {
    offset: usize,
    scalar: Scalar,
}

/// Checks the message's sizes and finds x, y, z.
fn layout(msg: &PointCloud2) -> Result<[Coordinate; 3], CloudError> {
    let frame_id = || msg.header.frame_id.clone();
    // A field past the end of a point means the layout is not what the publisher meant, even if
    // it is not a coordinate.
    for field in &msg.fields {
        let Some(scalar) = field.scalar() else { continue };
        let size = scalar.size() as u64 * field.count as u64;
        if field.offset as u64 + size > msg.point_step as u64 {
            return Err(CloudError::FieldPastPointStep {
                frame_id: frame_id(),
                field: field.name.clone(),
                offset: field.offset,
                size,
                point_step: msg.point_step,
            });
        }
    }
    let mut coordinates = Vec::with_capacity(3);
    for name in ["x", "y", "z"] {
        let field =
            msg.fields
                .iter()
                .find(|f| f.name == name)
                .ok_or_else(|| CloudError::MissingPointField {
                    frame_id: frame_id(),
                    field: name,
                    present: msg.fields.iter().map(|f| f.name.clone()).collect(),
                })?;
        let scalar = field.scalar().ok_or_else(|| CloudError::UnknownDatatype {
            frame_id: frame_id(),
            field: name.to_string(),
            datatype: field.datatype,
        })?;
        if field.count == 0 {
            return Err(CloudError::EmptyField {
                frame_id: frame_id(),
                field: name.to_string(),
            });
        }
        coordinates.push(Coordinate {
            offset: field.offset as usize,
            scalar,
        });
    }
    if (msg.row_step as u64) < msg.width as u64 * msg.point_step as u64 {
        return Err(CloudError::RowStepTooSmall {
            frame_id: frame_id(),
            row_step: msg.row_step,
            width: msg.width,
            point_step: msg.point_step,
        });
    }
    let expected = msg.height as u64 * msg.row_step as u64;
    if msg.data.len() as u64 != expected {
        return Err(CloudError::DataSize {
            frame_id: frame_id(),
            actual: msg.data.len(),
            expected,
            height: msg.height,
            row_step: msg.row_step,
        });
    }
    let [x, y, z]: [Coordinate; 3] = coordinates
        .try_into()
        .unwrap_or_else(|_| unreachable!("three names"));
    Ok([x, y, z])
}

/// The valid points of a cloud, row by row: x, y, z of any datatype at any offsets, in either
/// byte order, with any padding between points and rows.
///
/// Points with a NaN or infinite coordinate are dropped, and so are points at exactly (0, 0, 0),
/// which is how realsense2_camera's ordered clouds mark pixels without depth.
pub fn decode_points(msg: &PointCloud2) -> Result<Vec<Point3<f64>>, CloudError> {
    let [x, y, z] = layout(msg)?;
    let (width, point_step, row_step) = (msg.width as usize, msg.point_step as usize, msg.row_step as usize);
    let mut points = Vec::with_capacity(msg.height as usize * width);
    let big = msg.is_bigendian;
    for row in 0..msg.height as usize {
        let row_bytes = &msg.data[row * row_step..row * row_step + width * point_step];
        for point in row_bytes.chunks_exact(point_step.max(1)).take(width) {
            let p = Point3::new(
                x.scalar.read(&point[x.offset..], big),
                y.scalar.read(&point[y.offset..], big),
                z.scalar.read(&point[z.offset..], big),
            );
            let finite = p.iter().all(|c| c.is_finite());
            if finite && !(p.x == 0.0 && p.y == 0.0 && p.z == 0.0) {
                points.push(p);
            }
        }
    }
    Ok(points)
}

/// Bytes per point in the layout `encode_points` writes: x, y, z FLOAT32 and 4 bytes of padding,
/// as realsense2_camera publishes without colour.
pub const ENCODED_POINT_STEP: u32 = 16;

/// An unordered cloud in realsense2_camera's colourless layout: x, y, z FLOAT32 at offsets 0, 4,
/// 8, point_step 16, height 1, little endian, is_dense.
///
/// Points with a non-finite coordinate are left out, so that `is_dense` holds.
pub fn encode_points(points: &[Point3<f64>], header: Header) -> PointCloud2 {
    let valid: Vec<&Point3<f64>> = points
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .collect();
    let mut data = Vec::with_capacity(valid.len() * ENCODED_POINT_STEP as usize);
    for p in &valid {
        for c in [p.x, p.y, p.z] {
            data.extend_from_slice(&(c as f32).to_le_bytes());
        }
        data.extend_from_slice(&[0u8; 4]);
    }
    let width = valid.len() as u32;
    PointCloud2 {
        header,
        height: 1,
        width,
        fields: vec![
            PointField::new("x", 0, PointField::FLOAT32),
            PointField::new("y", 4, PointField::FLOAT32),
            PointField::new("z", 8, PointField::FLOAT32),
        ],
        is_bigendian: false,
        point_step: ENCODED_POINT_STEP,
        row_step: width * ENCODED_POINT_STEP,
        data,
        is_dense: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encode_then_decode_round_trips_at_float32_precision() {
        let points = vec![
            Point3::new(0.5, -0.25, 1.0),
            Point3::new(1.1, 2.2, 3.3),
            Point3::new(f64::NAN, 0.0, 1.0),
        ];
        let header = Header {
            stamp: Time { sec: 3, nanosec: 7 },
            frame_id: "camera1_depth_optical_frame".into(),
        };
        let msg = encode_points(&points, header.clone());
        assert_eq!(
            (msg.width, msg.height, msg.point_step, msg.row_step),
            (2, 1, 16, 32)
        );
        assert_eq!(msg.data.len(), 32);
        assert_eq!(msg.header, header);
        let back = decode_points(&msg).unwrap();
        assert_eq!(back.len(), 2);
        for (a, b) in back.iter().zip(&points) {
            assert!((a - b).norm() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn unknown_datatype_of_a_coordinate_is_an_error() {
        let mut msg = encode_points(&[Point3::new(1.0, 2.0, 3.0)], Header::default());
        msg.fields[1].datatype = 9;
        let e = decode_points(&msg).unwrap_err();
        assert!(
            matches!(&e, CloudError::UnknownDatatype { field, datatype: 9, .. } if field == "y"),
            "{e}"
        );
    }

    #[test]
    fn serde_json_round_trip_keeps_every_field() {
        let msg = encode_points(&[Point3::new(1.0, 2.0, 3.0)], Header::default());
        let text = serde_json::to_string(&msg).unwrap();
        let back: PointCloud2 = serde_json::from_str(&text).unwrap();
        assert_eq!(back, msg);
    }
}
