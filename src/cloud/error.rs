//! The one error type of the `cloud` module: every variant names the file or the message field
//! that was wrong and what was expected, so a user can fix the input without reading our code.

use std::path::PathBuf;

/// What went wrong reading or writing a point-cloud file, or decoding a `PointCloud2`.
#[derive(Debug, thiserror::Error)]
pub enum CloudError {
    /// The operating system refused to read or write the file.
    #[error("{path}: cannot {action}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What we tried: "read" or "write".
        action: &'static str,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file's extension is none of the formats `read_cloud` knows.
    #[error("{path}: unknown point-cloud file extension {extension:?}: expected .ply, .pcd or .npy")]
    UnknownExtension {
        /// The file.
        path: PathBuf,
        /// Its extension, empty when it has none.
        extension: String,
    },
    /// The file's header is malformed.
    #[error("{path}: malformed {format} header: {detail}")]
    Header {
        /// The file.
        path: PathBuf,
        /// "PLY", "PCD" or "NPY".
        format: &'static str,
        /// What was found and what was expected.
        detail: String,
    },
    /// The header is fine but the data after it is not what the header promised.
    #[error("{path}: malformed {format} data: {detail}")]
    Data {
        /// The file.
        path: PathBuf,
        /// "PLY", "PCD" or "NPY".
        format: &'static str,
        /// What was found and what was expected.
        detail: String,
    },
    /// A valid file in an encoding we deliberately do not read.
    #[error("{path}: {format} encoding {encoding:?} is not supported: {hint}")]
    UnsupportedEncoding {
        /// The file.
        path: PathBuf,
        /// "PLY", "PCD" or "NPY".
        format: &'static str,
        /// The encoding the file declares.
        encoding: String,
        /// What to do instead.
        hint: &'static str,
    },
    /// The file has no coordinate field of this name.
    #[error("{path}: {format} file has no {field:?} field: expected x, y and z")]
    MissingFileField {
        /// The file.
        path: PathBuf,
        /// "PLY" or "PCD".
        format: &'static str,
        /// The missing field.
        field: String,
    },
    /// Two arrays that must have one entry per point differ in length.
    #[error("{path}: {what} has {actual} entries, expected one per point ({expected})")]
    LengthMismatch {
        /// The file being written.
        path: PathBuf,
        /// Which array, e.g. "normals".
        what: &'static str,
        /// Number of points.
        expected: usize,
        /// Length of the array.
        actual: usize,
    },
    /// A `PointCloud2` lacks one of the x, y, z fields.
    #[error("PointCloud2 (frame {frame_id:?}): no {field:?} field: expected x, y and z among {present:?}")]
    MissingPointField {
        /// The message's header.frame_id.
        frame_id: String,
        /// The missing field.
        field: &'static str,
        /// The fields the message has.
        present: Vec<String>,
    },
    /// A `PointCloud2` coordinate field has a datatype outside sensor_msgs' 1..=8.
    #[error(
        "PointCloud2 (frame {frame_id:?}): field {field:?} has datatype {datatype}: expected 1 (INT8) to 8 (FLOAT64)"
    )]
    UnknownDatatype {
        /// The message's header.frame_id.
        frame_id: String,
        /// The field.
        field: String,
        /// Its datatype.
        datatype: u8,
    },
    /// A `PointCloud2` coordinate field declares count 0, so it holds no value.
    #[error("PointCloud2 (frame {frame_id:?}): field {field:?} has count 0: expected at least 1")]
    EmptyField {
        /// The message's header.frame_id.
        frame_id: String,
        /// The field.
        field: String,
    },
    /// A `PointCloud2` field does not fit inside one point.
    #[error(
        "PointCloud2 (frame {frame_id:?}): field {field:?} at offset {offset} spans {size} bytes, past point_step {point_step}"
    )]
    FieldPastPointStep {
        /// The message's header.frame_id.
        frame_id: String,
        /// The field.
        field: String,
        /// Its offset in bytes.
        offset: u32,
        /// Its size in bytes (datatype size times count).
        size: u64,
        /// The message's point_step.
        point_step: u32,
    },
    /// A `PointCloud2` row cannot hold `width` points.
    #[error(
        "PointCloud2 (frame {frame_id:?}): row_step {row_step} is less than width {width} x point_step {point_step}"
    )]
    RowStepTooSmall {
        /// The message's header.frame_id.
        frame_id: String,
        /// The message's row_step.
        row_step: u32,
        /// The message's width.
        width: u32,
        /// The message's point_step.
        point_step: u32,
    },
    /// A `PointCloud2`'s data is not height x row_step bytes.
    #[error(
        "PointCloud2 (frame {frame_id:?}): data has {actual} bytes, expected height {height} x row_step {row_step} = {expected}"
    )]
    DataSize {
        /// The message's header.frame_id.
        frame_id: String,
        /// Length of data.
        actual: usize,
        /// height x row_step.
        expected: u64,
        /// The message's height.
        height: u32,
        /// The message's row_step.
        row_step: u32,
    },
}
