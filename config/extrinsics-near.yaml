# A camera layout for planning from captures: the two cameras at opposite corners of the table,
# as in config/extrinsics-opposite.yaml, but each just beyond its corner, about 1 m from the
# middle of the workspace: camera1 at (0.68, 0.44, 0.72), camera2 at (-0.66, -0.55, 0.70), both
# aimed at (0, 0, 0.1) (35-37 deg down). Same format as config/extrinsics.yaml.
#
# Why it exists: a D455's depth noise grows with the square of the distance, so from 1.0 m
# instead of 1.4 m it is about half as large (2.0-2.1 against 3.6-3.9 mm RMS), and the pads'
# contacts and the contact normals on legs, rungs and walls are known well enough for the
# friction cones and the wrench test: `dagdiff eval --capture --extrinsics config/extrinsics-near.yaml` at the shipped
# normal radius publishes pairs on the stool and the tray, most holding on the true mesh
# (README, measured results), where config/extrinsics-opposite.yaml publishes none at that radius.
# The cost: from this close to its corner neither camera sees the table's edge faces except
# edge-on, so ICP has nothing to fix the slides with and refuses every correction (reported,
# the extrinsics used as given): the layout needs an AprilTag calibration that is right to a
# few millimetres, and cannot recover a 1.5 cm error (tests/fusion.rs). ICP then only costs
# time: fusing two 848 x 480 captures of a stool took 93-99 ms median with it (ICP stops once it
# sees the weak constraint), 37-39 ms with `fusion.refine: false`
# (`DAGDIFF_BENCH_EXTRINSICS=config/extrinsics-near.yaml cargo bench --bench fusion`), so a cell
# calibrated well enough for this layout can turn it off.
world_frame: world
tag: {family: tag36h11, id: 0, size: 0.16}
cameras:
  camera1:
    frame_id: camera1_depth_optical_frame
    translation: [0.68, 0.44, 0.72]
    rotation: [0.42848, 0.787608, -0.388972, -0.211611]
    reprojection_rms_px: 0.4
  camera2:
    frame_id: camera2_depth_optical_frame
    translation: [-0.66, -0.55, 0.70]
    rotation: [0.803011, -0.37611, 0.196084, -0.418647]
    reprojection_rms_px: 0.4
