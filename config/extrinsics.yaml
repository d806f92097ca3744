# AprilTag calibration result: each camera's depth optical frame in the world frame.
# Written by `dagdiff calibrate` (or by hand); read by the node and by `dagdiff plan/fuse`.
# translation: metres; rotation: unit quaternion [qx, qy, qz, qw] (norm 1 within 1e-3, renormalised);
# reprojection_rms_px: the tag corners' reprojection error of the calibration, pixels.
# These sample values place the two D455s of the default cell 1.1 m from the table centre,
# one in front and one behind, both looking at the point (0, 0, 0.1).
world_frame: world
tag: {family: tag36h11, id: 0, size: 0.16}
cameras:
  camera1:
    frame_id: camera1_depth_optical_frame
    translation: [0.85, 0.55, 0.75]
    rotation: [-0.419378, -0.770878, 0.421157, 0.229121]
    reprojection_rms_px: 0.4
  camera2:
    frame_id: camera2_depth_optical_frame
    translation: [-0.85, 0.55, 0.75]
    rotation: [-0.419378, 0.770878, -0.421157, 0.229121]
    reprojection_rms_px: 0.4
