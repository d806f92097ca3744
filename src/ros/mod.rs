//! The ROS 2 edge of the pipeline: messages, the node, rosbag2 bags, replay and echo.
//!
//! DDS runs through ros2-client on RustDDS. Nothing here needs a ROS 2 installation: message
//! types are serde structs in `.msg` field order ([`msgs`]; PointCloud2 and its codec for any field
//! layout in [`pointcloud2`]), bags are read and written with the
//! mcap and rusqlite crates ([`bag`]), and [`netns`] keeps tests and demos inside a private
//! network namespace with only loopback (docs/design.md, Network safety).

pub mod action;
pub mod bag;
pub mod camera_cloud;
pub mod capture;
pub mod cdr;
pub mod cli;
pub mod dds;
pub mod echo;
pub mod markers;
pub mod msgs;
pub mod netns;
pub mod node;
pub mod params;
pub mod pointcloud2;
pub mod replay;
pub mod report;
pub mod rosout;
pub mod sync;
pub mod tf;
