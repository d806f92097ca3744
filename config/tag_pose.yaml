# The tag-pose file `dagdiff calibrate --tag-pose` reads: the AprilTag that defines the world
# frame, where it lies in the world, and per camera what the calibration cannot see.
#
# world_frame: name written to the extrinsics file (default world).
# tag.family:  tag36h11 (default), tag25h9, tag16h5 or tagStandard41h12.
# tag.id:      the expected id; frames showing only other ids are an error ("wrong id").
# tag.size:    edge of the black square in metres (not the printed sheet, not the white ring).
# tag.pose:    the tag frame in the world frame. Tag frame: origin at the tag's centre, x to the
#              printed tag's right, y to its top, z out of its face. The default cell puts the
#              tag flat on the table at the world origin, its top towards world +y, so the pose
#              is the identity. Translation in metres, rotation [qx, qy, qz, qw].
# cameras.NAME.frame_id:          the frame the camera's clouds carry (its depth optical frame).
# cameras.NAME.image_topic:       bag topic of its sensor_msgs/Image (default
#                                 /NAME/NAME/color/image_raw); only --bag uses it.
# cameras.NAME.camera_info_topic: bag topic of its sensor_msgs/CameraInfo (default
#                                 /NAME/NAME/color/camera_info).
# cameras.NAME.depth_to_image:    the depth optical frame's pose in the optical frame of the
#                                 images the tag is seen in (p_image = R p_depth + t). The tag is
#                                 seen in the colour stream, the clouds are in the depth optical
#                                 frame, so this transform is applied to the result. For a D455
#                                 it is what realsense2_camera publishes on
#                                 /NAME/NAME/extrinsics/depth_to_color (its rotation is a
#                                 column-major 3x3 matrix there: convert it to a quaternion).
#                                 Use the identity for images of the left infrared stream.
#
# The depth_to_image values below are PLACEHOLDERS of the right kind (a few centimetres along
# x, no rotation), not a measurement of any camera: replace them with your cameras' values.
world_frame: world
tag:
  family: tag36h11
  id: 0
  size: 0.16
  pose:
    translation: [0.0, 0.0, 0.0]
    rotation: [0.0, 0.0, 0.0, 1.0]
cameras:
  camera1:
    frame_id: camera1_depth_optical_frame
    image_topic: /camera1/camera1/color/image_raw
    camera_info_topic: /camera1/camera1/color/camera_info
    depth_to_image:
      translation: [-0.059, 0.0, 0.0]
      rotation: [0.0, 0.0, 0.0, 1.0]
  camera2:
    frame_id: camera2_depth_optical_frame
    image_topic: /camera2/camera2/color/image_raw
    camera_info_topic: /camera2/camera2/color/camera_info
    depth_to_image:
      translation: [-0.059, 0.0, 0.0]
      rotation: [0.0, 0.0, 0.0, 1.0]
