# AprilTag calibration result: each camera's depth optical frame in the world frame.
# Written by `dagdiff calibrate` (or by hand); read by the node and by `dagdiff plan/fuse`.
# translation: metres; rotation: unit quaternion [qx, qy, qz, qw] (norm 1 within 1e-3, renormalised);
# reprojection_rms_px: the tag corners' reprojection error of the calibration, pixels.
#
# Camera placement of the default D455 cell (world: origin on the table top midway between the
# arm bases, the xArm7 at y = -0.50 and the Lite 6 at y = +0.42, z up; the table top is
# 1.2 x 0.8 m, 4 cm thick). Both cameras stand beyond the table's +x/+y corner, each level and
# aimed at the point (0, 0, 0.1) (`objects::capture::look_at_optical_pose`):
#   camera1: azimuth 33 deg, 1.44 m from the table centre, 0.85 m up (33 deg down);
#   camera2: azimuth 59 deg, 1.41 m from the table centre, 0.75 m up (29 deg down),
#            0.86 m from the Lite 6 base.
# Why this way: camera2 is refined against camera1 by ICP, which needs surfaces both cameras
# see whose normals span every direction. The table top fixes height, roll and pitch; the
# table's +x and +y edge faces (both visible to both cameras only from beyond that corner) and
# the objects' +x and +y faces fix the slides and the yaw, even for a drum that spins on its
# axis. With the earlier placement (both cameras at y = +0.55, x = +-0.85) or any two cameras
# 60 deg or more apart, the shared faces have one horizontal direction at most, and ICP
# recovered a 1.5 cm / 1.5 deg error on 0 of 12 test objects; from here, to 2 mm / 0.2 deg
# on 13 of 24 trials, 2 per test object (tests/fusion.rs). The price: the objects' -x and -y
# sides are never seen. Camera1 is the ICP reference.
world_frame: world
tag: {family: tag36h11, id: 0, size: 0.16}
cameras:
  camera1:
    frame_id: camera1_depth_optical_frame
    translation: [0.9775, 0.6325, 0.8475]
    rotation: [-0.419378, -0.770878, 0.421157, 0.229121]
    reprojection_rms_px: 0.4
  camera2:
    frame_id: camera2_depth_optical_frame
    translation: [0.62, 1.02, 0.75]
    rotation: [-0.231868, -0.827863, 0.491838, 0.137754]
    reprojection_rms_px: 0.4
