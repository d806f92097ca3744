//! ROS 2 message types the node sends and receives, as serde structs.
//!
//! Fields are declared in the order of the `.msg` files, because CDR encodes a struct as its
//! fields in declaration order with no names: the order *is* the wire format. `uint8[]` fields use
//! `serde_bytes` so they encode as one length-prefixed block rather than element by element.
//! Header, Time and PointCloud2 come from [`crate::ros::pointcloud2`]; the log record for
//! `/rosout` is `ros2_client::Log`.

use serde::{Deserialize, Serialize};

use crate::geometry;
use crate::ros::pointcloud2::{Header, PointCloud2, Time};

/// A ROS 2 message type: its package and name, as `pkg/msg/Name` and as the DDS type name.
pub trait RosMessage {
    /// Package, e.g. `sensor_msgs`.
    const PACKAGE: &'static str;
    /// Type name inside the package, e.g. `PointCloud2`.
    const NAME: &'static str;

    /// `pkg/msg/Name`, the form rosbag2 stores and `ros2 topic` prints.
    fn ros_type() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }

    /// The name ros2-client needs to create a topic (DDS type `pkg::msg::dds_::Name_`).
    fn message_type_name() -> ros2_client::MessageTypeName {
        ros2_client::MessageTypeName::new(Self::PACKAGE, Self::NAME)
    }
}

/// Splits `pkg/msg/Name` (or `pkg/Name`) into package and name.
pub fn split_ros_type(ros_type: &str) -> Option<(&str, &str)> {
    let mut parts = ros_type.split('/');
    let package = parts.next().filter(|p| !p.is_empty())?;
    let second = parts.next()?;
    let (name, rest) = match parts.next() {
        Some(name) if second == "msg" => (name, parts.next()),
        Some(_) => return None,
        None => (second, None),
    };
    (rest.is_none() && !name.is_empty()).then_some((package, name))
}

/// geometry_msgs/Point.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// geometry_msgs/Point.x, m.
    pub x: f64,
    /// geometry_msgs/Point.y, m.
    pub y: f64,
    /// geometry_msgs/Point.z, m.
    pub z: f64,
}

/// geometry_msgs/Vector3.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// geometry_msgs/Vector3.x.
    pub x: f64,
    /// geometry_msgs/Vector3.y.
    pub y: f64,
    /// geometry_msgs/Vector3.z.
    pub z: f64,
}

/// geometry_msgs/Quaternion (x, y, z, w; the identity is w = 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// geometry_msgs/Quaternion.x: the i component.
    pub x: f64,
    /// geometry_msgs/Quaternion.y: the j component.
    pub y: f64,
    /// geometry_msgs/Quaternion.z: the k component.
    pub z: f64,
    /// geometry_msgs/Quaternion.w: the real component.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// geometry_msgs/Pose.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// geometry_msgs/Pose.position: the origin of the posed frame.
    pub position: Point,
    /// geometry_msgs/Pose.orientation: the rotation of the posed frame.
    pub orientation: Quaternion,
}

impl From<&geometry::Pose> for Pose {
    fn from(p: &geometry::Pose) -> Pose {
        let t = p.translation.vector;
        let q = p.rotation.quaternion();
        Pose {
            position: Point {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            orientation: Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }
}

impl Pose {
    /// The pose as an isometry; `None` when the quaternion is zero or not finite.
    pub fn to_isometry(&self) -> Option<geometry::Pose> {
        let o = self.orientation;
        let p = self.position;
        geometry::pose_from_xyz_quat([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])
    }
}

/// std_msgs/ColorRGBA, components in 0..1.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRGBA {
    /// std_msgs/ColorRGBA.r: red.
    pub r: f32,
    /// std_msgs/ColorRGBA.g: green.
    pub g: f32,
    /// std_msgs/ColorRGBA.b: blue.
    pub b: f32,
    /// std_msgs/ColorRGBA.a: opacity, 1 opaque.
    pub a: f32,
}

/// builtin_interfaces/Duration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    /// builtin_interfaces/Duration.sec: whole seconds.
    pub sec: i32,
    /// builtin_interfaces/Duration.nanosec: nanoseconds on top of `sec`, below 1e9.
    pub nanosec: u32,
}

/// sensor_msgs/CompressedImage (only carried inside Marker, always empty here).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// sensor_msgs/CompressedImage.header: capture stamp and camera frame.
    pub header: Header,
    /// sensor_msgs/CompressedImage.format: the codec, e.g. `jpeg` or `png`.
    pub format: String,
    /// sensor_msgs/CompressedImage.data: the compressed image bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// sensor_msgs/Image: the calibration reads camera frames (mono8, mono16, rgb8, bgr8, rgba8,
/// bgra8) from bags with it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// sensor_msgs/Image.header: capture stamp and the camera's optical frame.
    pub header: Header,
    /// sensor_msgs/Image.height: rows, pixels.
    pub height: u32,
    /// sensor_msgs/Image.width: columns, pixels.
    pub width: u32,
    /// Pixel encoding, e.g. `mono8`, `rgb8`.
    pub encoding: String,
    /// sensor_msgs/Image.is_bigendian: 1 when multi-byte pixels are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// sensor_msgs/Image.data: `height` rows of `step` bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// sensor_msgs/RegionOfInterest.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// sensor_msgs/RegionOfInterest.x_offset: leftmost column of the region, pixels.
    pub x_offset: u32,
    /// sensor_msgs/RegionOfInterest.y_offset: topmost row of the region, pixels.
    pub y_offset: u32,
    /// sensor_msgs/RegionOfInterest.height: rows, pixels; 0 with `width` 0: the full image.
    pub height: u32,
    /// sensor_msgs/RegionOfInterest.width: columns, pixels.
    pub width: u32,
    /// sensor_msgs/RegionOfInterest.do_rectify: whether the region is to be rectified.
    pub do_rectify: bool,
}

/// sensor_msgs/CameraInfo: a camera's intrinsics (`k`, row-major), distortion (`d`, by
/// `distortion_model`), rectification and projection. Fixed-size arrays encode without a length
/// in CDR, which serde's tuples for `[f64; N]` do.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// sensor_msgs/CameraInfo.header: stamp and the camera's optical frame.
    pub header: Header,
    /// sensor_msgs/CameraInfo.height: image rows the calibration is for, pixels.
    pub height: u32,
    /// sensor_msgs/CameraInfo.width: image columns the calibration is for, pixels.
    pub width: u32,
    /// sensor_msgs/CameraInfo.distortion_model: e.g. `plumb_bob`, `rational_polynomial`.
    pub distortion_model: String,
    /// sensor_msgs/CameraInfo.d: the distortion coefficients of `distortion_model`.
    pub d: Vec<f64>,
    /// sensor_msgs/CameraInfo.k: the intrinsic matrix [fx 0 cx; 0 fy cy; 0 0 1], row-major, pixels.
    pub k: [f64; 9],
    /// sensor_msgs/CameraInfo.r: the 3x3 rectification rotation, row-major.
    pub r: [f64; 9],
    /// sensor_msgs/CameraInfo.p: the 3x4 projection matrix of the rectified image, row-major.
    pub p: [f64; 12],
    /// sensor_msgs/CameraInfo.binning_x: pixels combined horizontally; 0 or 1: none.
    pub binning_x: u32,
    /// sensor_msgs/CameraInfo.binning_y: pixels combined vertically; 0 or 1: none.
    pub binning_y: u32,
    /// sensor_msgs/CameraInfo.roi: the subwindow of the full image that was sent; all zero: the
    /// full image.
    pub roi: RegionOfInterest,
}

/// visualization_msgs/UVCoordinate.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UVCoordinate {
    /// visualization_msgs/UVCoordinate.u: horizontal texture coordinate, 0..1.
    pub u: f32,
    /// visualization_msgs/UVCoordinate.v: vertical texture coordinate, 0..1.
    pub v: f32,
}

/// visualization_msgs/MeshFile.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    /// visualization_msgs/MeshFile.filename: the mesh's file name; its extension gives the
    /// format.
    pub filename: String,
    /// visualization_msgs/MeshFile.data: the mesh file's bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// visualization_msgs/Marker (Humble and later field set).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// visualization_msgs/Marker.header: the frame `pose` and `points` are in.
    pub header: Header,
    /// visualization_msgs/Marker.ns: the namespace; `ns` and `id` name the marker.
    pub ns: String,
    /// visualization_msgs/Marker.id: the marker's number within `ns`.
    pub id: i32,
    /// visualization_msgs/Marker.type: the shape, e.g. `Marker::LINE_LIST` or
    /// `Marker::TEXT_VIEW_FACING`.
    #[serde(rename = "type")]
    pub marker_type: i32,
    /// `Marker::ADD` or `Marker::DELETEALL`; the message's DELETE (2) is not sent here.
    pub action: i32,
    /// visualization_msgs/Marker.pose: the marker's frame in `header.frame_id`.
    pub pose: Pose,
    /// visualization_msgs/Marker.scale: the size, m; for lines x is the width, for text z the
    /// height of a capital letter.
    pub scale: Vector3,
    /// visualization_msgs/Marker.color: the colour of the whole marker.
    pub color: ColorRGBA,
    /// Zero: the marker stays until replaced or deleted.
    pub lifetime: Duration,
    /// visualization_msgs/Marker.frame_locked: whether the marker follows its frame as it moves.
    pub frame_locked: bool,
    /// visualization_msgs/Marker.points: the vertices of a line list or strip, in `pose`'s
    /// frame.
    pub points: Vec<Point>,
    /// visualization_msgs/Marker.colors: one colour per point; empty: `color` throughout.
    pub colors: Vec<ColorRGBA>,
    /// visualization_msgs/Marker.texture_resource: a texture's URI (`embedded://` for
    /// `texture`).
    pub texture_resource: String,
    /// visualization_msgs/Marker.texture: an embedded texture image.
    pub texture: CompressedImage,
    /// visualization_msgs/Marker.uv_coordinates: one texture coordinate per point.
    pub uv_coordinates: Vec<UVCoordinate>,
    /// visualization_msgs/Marker.text: what a TEXT_VIEW_FACING marker shows.
    pub text: String,
    /// visualization_msgs/Marker.mesh_resource: a MESH_RESOURCE marker's mesh URI.
    pub mesh_resource: String,
    /// visualization_msgs/Marker.mesh_file: an embedded mesh file.
    pub mesh_file: MeshFile,
    /// visualization_msgs/Marker.mesh_use_embedded_materials: the mesh's own materials
    /// instead of `color`.
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    /// visualization_msgs/Marker.LINE_LIST: a line segment per pair of `points`.
    pub const LINE_LIST: i32 = 5;
    /// visualization_msgs/Marker.TEXT_VIEW_FACING: `text` at `pose`, turned to the viewer.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// visualization_msgs/Marker.ADD: create the marker, or replace the one with its ns and id.
    pub const ADD: i32 = 0;
    /// visualization_msgs/Marker.DELETEALL: remove every marker (of the display, or of `ns`).
    pub const DELETEALL: i32 = 3;
}

/// visualization_msgs/MarkerArray.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    /// visualization_msgs/MarkerArray.markers: applied in order.
    pub markers: Vec<Marker>,
}

/// dagdiff_msgs/ArmGrasp: one arm's grasp of a pair.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ArmGrasp {
    /// Arm name from the config, e.g. `xarm7`.
    pub arm: String,
    /// TCP pose in the array's header.frame_id.
    pub tcp_pose: Pose,
    /// The TCP backed off along its approach axis.
    pub pregrasp_pose: Pose,
    /// Jaw opening at contact, m.
    pub width: f32,
    /// IK solution, in the arm URDF's joint order.
    pub joint_positions: Vec<f64>,
    /// The names of `joint_positions`, same order: the arm's `prefix` and the URDF's joint
    /// names (empty when reach is off).
    pub joint_names: Vec<String>,
}

/// dagdiff_msgs/DualGrasp: a ranked grasp pair.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DualGrasp {
    /// Two entries, one per arm.
    pub arms: Vec<ArmGrasp>,
    /// Ranking score, higher is better.
    pub score: f32,
    /// Model energy (NaN for the analytic planner).
    pub energy: f32,
    /// Force-closure head (NaN for the analytic planner).
    pub fc_probability: f32,
    /// Collision head, the larger of the two grippers (NaN for the analytic planner).
    pub collision_probability: f32,
    /// Analytic wrench-test margin on the observed cloud.
    pub fc_margin: f32,
    /// The analytic dual-arm test passed on the observed cloud.
    pub force_closure: bool,
}

/// dagdiff_msgs/DualGraspArray: the ranked pairs of one plan, best first.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DualGraspArray {
    /// Stamp of the clouds planned on; frame_id is the world frame.
    pub header: Header,
    /// dagdiff_msgs/DualGraspArray.grasps: the pairs, best first.
    pub grasps: Vec<DualGrasp>,
    /// `diffusion` or `analytic`.
    pub planner: String,
    /// Seconds from clouds received to publish.
    pub planning_time: f32,
    /// Pairs sampled before verification.
    pub candidates: u32,
    /// kg: the load every pair was verified for.
    pub object_mass: f32,
    /// Why the array is empty or what was degraded (`STATUS_*` of the .msg file;
    /// `plan::report::PlanStatus`).
    pub status: u8,
    /// That in words ("" when OK).
    pub message: String,
}

/// geometry_msgs/Transform: where a child frame is in its parent.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// geometry_msgs/Transform.translation: the child's origin in the parent, m.
    pub translation: Vector3,
    /// geometry_msgs/Transform.rotation: the child's axes in the parent.
    pub rotation: Quaternion,
}

impl From<&geometry::Pose> for Transform {
    fn from(p: &geometry::Pose) -> Transform {
        let pose = Pose::from(p);
        Transform {
            translation: Vector3 {
                x: pose.position.x,
                y: pose.position.y,
                z: pose.position.z,
            },
            rotation: pose.orientation,
        }
    }
}

impl Transform {
    /// `parent_from_child` as an isometry; `None` when the quaternion is zero or not finite.
    pub fn to_isometry(&self) -> Option<geometry::Pose> {
        let (t, q) = (self.translation, self.rotation);
        geometry::pose_from_xyz_quat([t.x, t.y, t.z], [q.x, q.y, q.z, q.w])
    }
}

/// geometry_msgs/TransformStamped: `header.frame_id` is the parent.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// geometry_msgs/TransformStamped.header: stamp and the parent frame.
    pub header: Header,
    /// geometry_msgs/TransformStamped.child_frame_id: the frame the transform places.
    pub child_frame_id: String,
    /// geometry_msgs/TransformStamped.transform: parent_from_child.
    pub transform: Transform,
}

/// tf2_msgs/TFMessage, what /tf and /tf_static carry.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TFMessage {
    /// tf2_msgs/TFMessage.transforms: one edge of the frame tree each.
    pub transforms: Vec<TransformStamped>,
}

impl RosMessage for TFMessage {
    const PACKAGE: &'static str = "tf2_msgs";
    const NAME: &'static str = "TFMessage";
}

impl RosMessage for PointCloud2 {
    const PACKAGE: &'static str = "sensor_msgs";
    const NAME: &'static str = "PointCloud2";
}
impl RosMessage for MarkerArray {
    const PACKAGE: &'static str = "visualization_msgs";
    const NAME: &'static str = "MarkerArray";
}
impl RosMessage for DualGraspArray {
    const PACKAGE: &'static str = "dagdiff_msgs";
    const NAME: &'static str = "DualGraspArray";
}

/// Nanoseconds since the epoch of a ROS time stamp (negative seconds give negative values).
pub fn stamp_nanos(t: &Time) -> i64 {
    i64::from(t.sec) * 1_000_000_000 + i64::from(t.nanosec)
}

/// A ROS time stamp from nanoseconds since the epoch.
pub fn stamp_from_nanos(ns: i64) -> Time {
    Time {
        sec: ns.div_euclid(1_000_000_000) as i32,
        nanosec: ns.rem_euclid(1_000_000_000) as u32,
    }
}

/// The wall clock as a ROS time stamp.
pub fn now_stamp() -> Time {
    let since = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    stamp_from_nanos(since.as_nanos() as i64)
}

const DAGDIFF_ARM_GRASP: &str = include_str!("../../msg/msg/ArmGrasp.msg");
const DAGDIFF_DUAL_GRASP: &str = include_str!("../../msg/msg/DualGrasp.msg");
const DAGDIFF_DUAL_GRASP_ARRAY: &str = include_str!("../../msg/msg/DualGraspArray.msg");

const STD_HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const BUILTIN_TIME: &str = "int32 sec\nuint32 nanosec\n";
const GEOMETRY_POSE: &str = "Point position\nQuaternion orientation\n";
const GEOMETRY_POINT: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const GEOMETRY_QUATERNION: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
const SENSOR_POINT_CLOUD2: &str = "std_msgs/Header header\nuint32 height\nuint32 width\n\
    PointField[] fields\nbool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\n\
    bool is_dense\n";
const SENSOR_POINT_FIELD: &str = "uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\n\
    uint8 INT32=5\nuint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\n\
    uint8 datatype\nuint32 count\n";

/// Joins a main definition and its dependencies in the `ros2msg` layout rosbag2 stores
/// (each dependency after a line of 80 `=` and `MSG: pkg/Type`).
fn ros2msg(main: &str, deps: &[(&str, &str)]) -> String {
    let mut text = main.trim_end().to_string();
    text.push('\n');
    for (name, def) in deps {
        text.push_str(&"=".repeat(80));
        text.push_str("\nMSG: ");
        text.push_str(name);
        text.push('\n');
        text.push_str(def.trim_end());
        text.push('\n');
    }
    text
}

/// The full `ros2msg` definition (with its dependencies) of a type this crate writes to bags, or
/// `None` for a type it does not know.
pub fn message_definition(ros_type: &str) -> Option<String> {
    match ros_type {
        "sensor_msgs/msg/PointCloud2" => Some(ros2msg(
            SENSOR_POINT_CLOUD2,
            &[
                ("std_msgs/Header", STD_HEADER),
                ("builtin_interfaces/Time", BUILTIN_TIME),
                ("sensor_msgs/PointField", SENSOR_POINT_FIELD),
            ],
        )),
        "dagdiff_msgs/msg/DualGraspArray" => Some(ros2msg(
            DAGDIFF_DUAL_GRASP_ARRAY,
            &[
                ("std_msgs/Header", STD_HEADER),
                ("builtin_interfaces/Time", BUILTIN_TIME),
                ("dagdiff_msgs/DualGrasp", DAGDIFF_DUAL_GRASP),
                ("dagdiff_msgs/ArmGrasp", DAGDIFF_ARM_GRASP),
                ("geometry_msgs/Pose", GEOMETRY_POSE),
                ("geometry_msgs/Point", GEOMETRY_POINT),
                ("geometry_msgs/Quaternion", GEOMETRY_QUATERNION),
            ],
        )),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_type_names_split_with_and_without_msg() {
        assert_eq!(
            split_ros_type("sensor_msgs/msg/PointCloud2"),
            Some(("sensor_msgs", "PointCloud2"))
        );
        assert_eq!(split_ros_type("std_msgs/String"), Some(("std_msgs", "String")));
        assert_eq!(split_ros_type("a/srv/B"), None);
        assert_eq!(split_ros_type("PointCloud2"), None);
        assert_eq!(split_ros_type("a/msg/B/c"), None);
        assert_eq!(DualGraspArray::ros_type(), "dagdiff_msgs/msg/DualGraspArray");
        assert_eq!(
            DualGraspArray::message_type_name().dds_msg_type(),
            "dagdiff_msgs::msg::dds_::DualGraspArray_"
        );
    }

    #[test]
    fn stamps_round_trip_through_nanoseconds() {
        for ns in [0i64, 1, 999_999_999, 1_700_000_000_123_456_789, -1] {
            assert_eq!(stamp_nanos(&stamp_from_nanos(ns)), ns);
        }
        assert_eq!(
            stamp_from_nanos(-1),
            Time {
                sec: -1,
                nanosec: 999_999_999
            }
        );
    }

    #[test]
    fn pose_converts_both_ways() {
        let p = geometry::pose_from_xyz_rpy([0.1, -0.2, 0.3], [0.3, -0.4, 1.2]);
        let m = Pose::from(&p);
        let back = m.to_isometry().unwrap();
        assert!((back.translation.vector - p.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&p.rotation) < 1e-12);
    }

    #[test]
    fn dagdiff_definition_lists_the_msg_files_fields_in_order() {
        let def = message_definition("dagdiff_msgs/msg/DualGraspArray").unwrap();
        let first: Vec<&str> = def
            .lines()
            .take(5)
            .map(|l| l.split_whitespace().nth(1).unwrap())
            .collect();
        assert_eq!(
            first,
            ["header", "grasps", "planner", "planning_time", "candidates"]
        );
        assert!(def.contains("MSG: dagdiff_msgs/ArmGrasp\nstring arm"));
        assert!(message_definition("std_msgs/msg/String").is_none());
    }
}
