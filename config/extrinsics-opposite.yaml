# An alternative camera layout: camera2 half a turn about the table's vertical axis from
# config/extrinsics.yaml, beyond the -x/-y corner (azimuth 239 deg, 1.41 m from the table
# centre, 0.75 m up), camera1 where it is. Same format as config/extrinsics.yaml.
#
# Why it exists: from one corner no antipodal grasp has both pads' sides seen, and with the
# free-space check nothing is planned on captures. From opposite corners each side of most
# objects is seen by one camera, and pairs planned on two captures hold on the true mesh
# (docs/results.md, "Opposite cameras"). The price: the cameras share only the table top and
# the objects' tops, which fix neither the slides nor the yaw, so ICP cannot refine camera2
# here; its gates (fusion.icp.min_cost_drop, min_constraint) refuse every correction and the
# AprilTag extrinsics are used as they are. With this layout the calibration must be right.
# Used by `dagdiff eval --capture --extrinsics config/extrinsics-opposite.yaml`.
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
    translation: [-0.62, -1.02, 0.75]
    rotation: [0.827863, -0.231868, 0.137754, -0.491838]
    reprojection_rms_px: 0.4
