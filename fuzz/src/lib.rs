//! What each fuzz target feeds its input to: the decoders `dagdiff` runs on outside input.
//! Errors are answers; a panic, a hang or a runaway allocation is the failure looked for. Each
//! returns how much it decoded (points, or a bag's messages), `None` when the input was refused.

#![warn(missing_docs)]

use std::path::Path;

use dagdiff::ros::pointcloud2::{decode_points, PointCloud2};

/// A CDR-encoded sensor_msgs/PointCloud2, as the node receives it, decoded to points.
pub fn pointcloud2(data: &[u8]) -> Option<usize> {
    let msg = dagdiff::ros::cdr::decode::<PointCloud2>(data).ok()?;
    decode_points(&msg).ok().map(|points| points.len())
}

/// A cloud file's bytes, parsed as the format `name`'s extension says (`x.ply`, `x.pcd`, `x.npy`).
pub fn cloud_file(name: &str, data: &[u8]) -> Option<usize> {
    dagdiff::cloud::io::parse_cloud(Path::new(name), data)
        .ok()
        .map(|cloud| cloud.points.len())
}

/// An MCAP bag: opened and every message read and, for clouds, decoded. The bag reader opens
/// files, so the input is written to a file of this process's own first.
pub fn mcap(data: &[u8]) -> Option<usize> {
    let file = std::env::temp_dir().join(format!("dagdiff-fuzz-{}.mcap", std::process::id()));
    std::fs::write(&file, data).ok()?;
    let read = read_bag(&file);
    let _ = std::fs::remove_file(&file);
    read
}

/// Opens `file` as a bag and reads its messages (at most 10,000), each payload also decoded as
/// a cloud: how many were read.
fn read_bag(file: &Path) -> Option<usize> {
    let bag = dagdiff::ros::bag::Bag::open(file).ok()?;
    let mut read = 0;
    for message in bag.messages().ok()?.take(10_000) {
        let Ok(message) = message else { break };
        pointcloud2(&message.payload);
        read += 1;
    }
    Some(read)
}
