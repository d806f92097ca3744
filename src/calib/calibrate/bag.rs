//! A camera's inputs from a rosbag2 bag: its image topic gives the frames, its camera-info
//! topic the intrinsics (the last message).

use std::path::Path;

use super::{CalibError, CameraInput, Frame};
use crate::calib::camera::Intrinsics;
use crate::calib::image::GrayImage;
use crate::calib::setup::TagSetup;
use crate::ros::bag::Bag;
use crate::ros::cdr;
use crate::ros::msgs::{CameraInfo, Image};

/// The inputs of every camera of `setup` from a rosbag2 bag: each camera's image topic gives
/// its frames, its camera-info topic its intrinsics (the last message). This keeps every grey
/// frame in memory; [`calibrate_bag`](super::calibrate_bag) calibrates from a bag of any length without.
pub fn inputs_from_bag(bag_path: &Path, setup: &TagSetup) -> Result<Vec<CameraInput>, CalibError> {
    let bag = Bag::open(bag_path)?;
    let cameras = bag_topics(&bag, setup)?;
    let intrinsics = bag_intrinsics(&bag, &cameras)?;
    let mut frames: Vec<Vec<Frame>> = vec![Vec::new(); cameras.len()];
    for_each_bag_frame(&bag, &cameras, |c, frame| {
        frames[c].push(frame);
        Ok(())
    })?;
    Ok(cameras
        .into_iter()
        .zip(intrinsics)
        .zip(frames)
        .map(|((cam, (intrinsics, intrinsics_origin)), frames)| CameraInput {
            name: cam.name,
            intrinsics,
            intrinsics_origin,
            frames,
        })
        .collect())
}

/// Each camera's intrinsics from the last message on its camera-info topic, with where they
/// came from (one pass over the bag, keeping one message per camera).
pub(super) fn bag_intrinsics(
    bag: &Bag,
    cameras: &[BagCamera],
) -> Result<Vec<(Intrinsics, String)>, CalibError> {
    let mut last: Vec<Option<Vec<u8>>> = vec![None; cameras.len()];
    for m in bag.messages()? {
        let m = m?;
        if let Some(c) = cameras.iter().position(|cam| cam.info_index == m.topic) {
            last[c] = Some(m.payload);
        }
    }
    let shown = bag.path.display();
    cameras
        .iter()
        .zip(last)
        .map(|(cam, payload)| {
            let origin = format!("{shown} {}", cam.info_topic);
            let payload = payload.ok_or_else(|| CalibError::MissingIntrinsics {
                camera: cam.name.clone(),
                detail: format!("{origin}: no message"),
            })?;
            let info: CameraInfo = cdr::decode(&payload).map_err(|e| CalibError::Decode {
                origin: origin.clone(),
                detail: e.to_string(),
            })?;
            Ok((Intrinsics::from_camera_info(&info, &origin)?, origin))
        })
        .collect()
}

/// Calls `f` with (camera index, frame) for each message on a camera's image topic, in bag
/// order, one decoded frame at a time.
pub(super) fn for_each_bag_frame(
    bag: &Bag,
    cameras: &[BagCamera],
    mut f: impl FnMut(usize, Frame) -> Result<(), CalibError>,
) -> Result<(), CalibError> {
    let shown = bag.path.display();
    for m in bag.messages()? {
        let m = m?;
        let Some(c) = cameras.iter().position(|cam| cam.image_index == m.topic) else {
            continue;
        };
        let origin = format!("{shown} {} at {} ns", cameras[c].image_topic, m.timestamp);
        let msg: Image = cdr::decode(&m.payload).map_err(|e| CalibError::Decode {
            origin: origin.clone(),
            detail: e.to_string(),
        })?;
        let image = GrayImage::from_msg(&msg, &origin)?;
        f(c, Frame { origin, image })?;
    }
    Ok(())
}

/// A camera's topics in a bag.
pub(super) struct BagCamera {
    pub(super) name: String,
    info_topic: String,
    info_index: usize,
    image_topic: String,
    image_index: usize,
}

/// Each camera of `setup` with its topics' indexes in `bag`; a missing topic names the setup
/// field that chose it.
pub(super) fn bag_topics(bag: &Bag, setup: &TagSetup) -> Result<Vec<BagCamera>, CalibError> {
    let shown = bag.path.display();
    let topic_list = || bag.topics.iter().map(|t| t.name.clone()).collect::<Vec<_>>();
    let mut cameras = Vec::new();
    for name in setup.cameras.keys() {
        let (image_topic, info_topic) = setup.topics(name).expect("camera of the setup");
        let Some(info_index) = bag.topic(&info_topic) else {
            return Err(CalibError::MissingIntrinsics {
                camera: name.clone(),
                detail: format!(
                    "{shown} has no topic {info_topic} (cameras.{name}.camera_info_topic); its topics: {:?}",
                    topic_list()
                ),
            });
        };
        let Some(image_index) = bag.topic(&image_topic) else {
            return Err(CalibError::NoFrames {
                camera: name.clone(),
                detail: format!(
                    "{shown} has no topic {image_topic} (cameras.{name}.image_topic); its topics: {:?}",
                    topic_list()
                ),
            });
        };
        cameras.push(BagCamera {
            name: name.clone(),
            info_topic,
            info_index,
            image_topic,
            image_index,
        });
    }
    Ok(cameras)
}
