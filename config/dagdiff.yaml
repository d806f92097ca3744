# dagdiff configuration. Every key is required unless marked optional; the values below are the
# defaults. Units: metres, radians, seconds, newtons, kilograms. Unknown keys are an error.
# Check a file with `dagdiff check-config --config FILE` (prints "ok" or the bad key's path).

# Frame of every published pose: the cell frame the AprilTag calibration defines.
world_frame: world

# AprilTag calibration result (camera poses in world_frame), relative to this file's folder.
extrinsics: extrinsics.yaml

# The two arms. World origin: on the table surface midway between the arm bases, z up.
arms:
  - name: xarm7                       # name used in published ArmGrasp.arm
    urdf: ../urdf/xarm7.urdf          # relative to this file's folder
    flange_link: link_eef             # URDF link the gripper mounts on
    base: {xyz: [0.0, -0.50, 0.0], rpy: [0.0, 0.0, 1.5707963]}   # base in world; x faces the table centre
    home: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]                     # IK seed, URDF joint order
    payload: 3.5                      # kg at the flange, gripper included (UFactory xArm7 specification: 3.5 kg)
    prefix: L_                        # the driver's link/joint name prefix (xarm_ros2 dual driver: prefix_1 L_,
                                      # prefix_2 R_; default ""): joint_names and the base's TF frame carry it
    gripper:
      model: xArm Gripper
      tcp_offset: 0.172               # flange z to TCP (vendor default TCP)
      min_opening: 0.0                # narrowest jaw opening that still holds
      max_opening: 0.085              # widest jaw opening
      finger_length: 0.055            # palm face to fingertip, along approach z
      finger_width: 0.032             # finger/pad size along x
      finger_thickness: 0.012         # finger size along the closing axis y
      pad_length: 0.025               # pad along z, centred on the TCP, ending at the fingertip
      palm: [0.075, 0.120, 0.090]     # gripper body behind the fingers: x, y, z extents
      mass: 0.802                     # kg (UFactory xArm Gripper technical specifications: weight 802 g)
      grip_force: 30.0                # N per jaw, the bound on each contact force (same source: maximum clamping force 30 N)
  - name: lite6
    urdf: ../urdf/lite6.urdf
    flange_link: link_eef
    base: {xyz: [0.0, 0.42, 0.0], rpy: [0.0, 0.0, -1.5707963]}
    home: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    payload: 0.6                      # kg at the flange, gripper included (UFactory Lite 6 specification: 600 g)
    prefix: R_
    gripper:
      model: Lite 6 gripper           # open/close only: takes thin features (rims, handles, edges)
      tcp_offset: 0.0836
      min_opening: 0.0
      max_opening: 0.044
      finger_length: 0.023
      finger_width: 0.015
      finger_thickness: 0.008
      pad_length: 0.015
      palm: [0.0775, 0.0773, 0.060]
      mass: 0.28                      # kg (xarm_ros2's Lite 6 gripper model); leaves 0.32 kg of the payload for the object
      grip_force: 10.0                # N per jaw: no vendor figure found for this open/close gripper; an assumed,
                                      # conservative bound (measure yours and set it). The payload decides first.

# The cameras: name (key in the extrinsics file), PointCloud2 topic, frame id of its clouds.
# Defaults are realsense2_camera's multi-camera names.
cameras:
  - {name: camera1, topic: /camera1/camera1/depth/color/points, frame_id: camera1_depth_optical_frame}
  - {name: camera2, topic: /camera2/camera2/depth/color/points, frame_id: camera2_depth_optical_frame}

# Points outside this world-frame box are dropped before planning.
workspace: {min: [-0.6, -0.6, -0.05], max: [0.6, 0.6, 1.0]}

# Cloud preprocessing.
cloud:
  voxel: 0.005                        # voxel-grid downsampling edge
  normal_neighbours: 20               # neighbours for PCA normals
  outlier_neighbours: 16              # statistical outlier removal: neighbours ...
  outlier_std_ratio: 2.0              # ... and the mean-distance threshold in standard deviations

# Checks every published pair passes, for the object the cell lifts. Each contact force stays within
# its gripper's grip_force, and the net force of one gripper's two contacts within what its arm
# carries beyond the gripper (arms[].payload - arms[].gripper.mass). The paper's metrics in
# `dagdiff eval` keep DG16M's own load (6 kg at 60 N per contact, g = 10) whatever is set here.
verification:
  friction: 0.4                       # Coulomb friction coefficient at the pads
  object_mass: 0.5                    # kg unless the request names one (--mass, the node's object_mass): shared evenly,
                                      # 0.25 kg an arm, within the Lite 6's 0.32 kg beyond its gripper
  gravity: 9.81                       # m/s^2 along world -z; gravity acts at the cloud's centre estimate
  lift_height: 0.10                   # the lift pairs must survive: this high ...
  lift_time: 0.5                      # ... in this long on a smoothstep, peak acceleration 6 h / T^2 = 2.4 m/s^2
                                      # (the load is the weight plus 24 %)
  collision_margin: 0.002             # clearance from the observed cloud and between grippers
  load_safety: 1.2                    # published pairs hold this many times the load on the observed
                                      # cloud (the wrench test itself asks for 1): covers sensing error;
                                      # the arms carry at most their payload of the load itself
  min_closure_margin: 0.001           # and are in force closure by at least this Ferrari-Canny margin (unit
                                      # contact forces, torques over the object's radius; 0 turns it off)

planner:
  seed: 0                             # seed of every random choice
  top_k: 10                           # pairs published, best first
  approach_distance: 0.10             # pre-grasp: TCP backed off along -approach
  distinct_distance: 0.02             # pairs whose grasps are all this close (and within 20 deg) count once
  analytic:                           # antipodal grasps wherever a jaw fits (the node's planner without a model)
    contact_spacing: 0.004            # first contacts: the cloud's points, one per voxel of this edge (m); from each,
                                      # the antipodal ray along the inward normal measures the part's thickness
    contact_budget: 400               # most contacts verified per gripper, of those whose thickness fits its jaws,
                                      # shared over the features they make (handles, rims, edges; equal shares first)
    rolls: 7                          # approaches per contact, turned about the closing axis: over [-90, 90] deg
                                      # from top-down for world-frame clouds (on the table), the full circle otherwise
    max_grasps: 200                   # single-arm grasps kept per gripper after verification and reach, shared over features
    backoff_distance: 0.10            # approach path checked for collision (the space the open gripper sweeps), from the
                                      # grasp back this far (m); at least approach_distance: the arm comes in from the
                                      # pre-grasp (DG16M: 11 poses over 5 cm)
    min_pair_separation: 0.10         # pairs with grasp centres closer than this are skipped
    pair_budget: 20000                # most pairs given the wrench test per plan, those straddling the centre of
                                      # gravity most squarely first
  capability:                         # reach first: each arm's capability map (optional section; each key optional)
    enabled: true                     # drop single grasps no capability map admits, before pairing (false: the wrist bound only)
    cache_dir: null                   # folder of the cached maps, relative to this file; null: $XDG_CACHE_HOME/dagdiff or
                                      # ~/.cache/dagdiff. Built once from the URDF (about 9 s for both arms, release
                                      # build), rebuilt when the URDF, the arm's keys or these change
    voxel_size: 0.05                  # TCP-position voxel edge over the workspace box, m (each reached voxel also marks
                                      # its 26 neighbours: no IK-solvable grasp dropped in 2559 tried)
    directions: 100                   # approach bins on a Fibonacci sphere (about 0.35 rad apart)
    ik_attempts: 2                    # random IK starts per cell after the neighbours' solutions and home
  diffusion:                          # the learned sampler (optional section; each key optional, defaults below)
    model: null                       # model folder, relative to this file; null (the default) plans with the
                                      # analytic sampler. The shipped ../models/dagdiff-small runs (use
                                      # `--model models/dagdiff-small` with plan and eval): on the test split it publishes
                                      # on more objects than the analytic sampler but a lower share of its pairs hold on
                                      # the mesh (97.6 against 98.5 % over three seeds), so the node does not
                                      # use it by default.
    threads: 1                        # ONNX Runtime intra-op threads per session (1 gives the steadiest latency)
    sampler_threads: 0                # the batch is split across this many threads, each stepping its share through its
                                      # own ONNX Runtime session; 0: one per core (the samples do not depend on it, but for
                                      # float rounding)
    batch: 64                         # pairs sampled per plan, B (paper's demo: 300)
    steps: 15                         # annealed Langevin steps, T (paper: 250; chosen from the T sweep with cross pairs,
                                      # three seeds; docs/design.md)
    collision_steps: 10               # the last t_c steps add collision guidance (paper: the last 50 of 250)
    schedule: geometric               # noise levels of the annealed steps: geometric (evenly in log sigma down to the
                                      # model's smallest level) or linear_time (diffusion time evenly from 1 to 1/T,
                                      # the paper's code; it never reaches the small levels where grasps are placed)
    fit_steps: 0                      # noise-free steps at the smallest noise level (paper's code: 25; none measured as
                                      # good, three seeds)
    step_size: 0.5                    # Langevin step / sigma^2 (paper's code: about 1.0)
    noise_scale: 0.5                  # injected noise scale (paper's code: 0.5)
    fc_scale: 1.0                     # force-closure guidance weight, times phase^2 (paper's code: 1)
    collision_scale: 1.0              # collision guidance weight in the last collision_steps
    init_translation_std: 0.25        # initial positions ~ N(cloud centroid, this^2), m (paper: 0.25 normalised)
    fallback_analytic: true           # no sampled pair verified -> plan again with the analytic sampler
    snap: true                        # a sampled grasp failing the single-grasp checks -> the nearest antipodal
                                      # grasp that passes them, keeping the sample's approach as far as it can
                                      # (not in the paper; the pair tests then run as for any pair)
    snap_radius: 0.06                 # farthest a sampled TCP may be from the cloud and still be snapped, m
    snap_points: 8                    # cloud points nearest a sampled TCP tried as the snapped grasp's contact
    snap_rolls: 8                     # approaches per snapped contact: the sample's, then +-45 deg about the closing axis, +-90, ...
    cross_pairs: 128                  # also test this many pairs made across samples (one sample's grasp for the first arm, another's
                                      # for the second), those straddling the centre of gravity most squarely first; 0: sampled pairs only

# Fusing the two cameras' clouds (optional section; each key optional, the defaults are below).
fusion:
  refine: true                        # refine camera2 against camera1 by ICP (false: trust extrinsics)
  table_band: 0.04                    # points below this height (world z) are table candidates
  table_threshold: 0.008              # points within this of the fitted table plane, or under it, are removed (3.5 sigma of D455 noise at 1.2 m)
  table_iterations: 100               # RANSAC planes tried for the table
  icp_region_margin: 0.10             # ICP uses the points within this xy margin of camera1's object
  cluster_tolerance: 0.015            # object clustering: points closer than this are connected
  min_cluster_points: 50              # smallest cluster kept as the object
  normal_radius: 0.01                 # object normals: PCA of the fused points within this radius
  icp_max_points: 1500                # most camera2 points ICP matches (thinned evenly)
  icp:                                # point-to-plane ICP with a robust kernel, gated
    max_iterations: 40                # most Gauss-Newton iterations
    initial_max_distance: 0.08        # first correspondence distance: at least the worst misalignment
    final_max_distance: 0.01          # it halves down to this; also the fitness inlier distance
    kernel: tukey                     # tukey (rejects outliers) or huber (bounds them); width = distance
    convergence_translation: 0.0001   # converged when a final-distance step moves less than this, m ...
    convergence_rotation: 0.0001      # ... and turns less than this, rad
    max_normal_angle: 0.5235987755982989  # matches whose normals differ by more (30 deg) are ignored, rad
    prior_weight: 0.0002              # pull of the prior that the extrinsics are right, per match and metre
    normal_neighbours: 12             # neighbours per target normal (only matched targets get one)
    source_voxel: 0.01                # camera2's points thinned to one per voxel of this edge for ICP
    min_fitness: 0.25                 # gate: least share of camera2 points matched within final_max_distance
    max_rmse: 0.006                   # gate: largest RMS point-to-plane residual of those matches
    max_correction_translation: 0.08  # gate: largest correction trusted, m (1.5 cm + 1.5 deg moves the object ~5 cm) ...
    max_correction_rotation: 0.0873   # ... and rad (5 deg)
    min_constraint: 0.015             # gate: weakest motion's constraint per inlier (1/3 all round, 0 on a plane)
    min_cost_drop: 0.04               # gate: least drop of the fit's cost (share of camera2 points; unmatched 1, matched (residual/final distance)^2) from the extrinsics to the correction, per cm it moves the points (counted up to 2 final distances): below it the extrinsics fit about as well
  table_top:                          # the table as built (top at world z = 0): its edge faces anchor ICP
    anchor: true                      # ICP also matches camera2's view of the edge faces against them (false: against camera1's points alone)
    centre: [0.0, 0.0]                # centre of the top's rectangle in the world xy plane, m
    size: [1.2, 0.8]                  # its extent along world x and y, m
    thickness: 0.04                   # height of the vertical edge faces below the top, m
  free_space:                         # what the cameras saw as empty: grasps planned on fused clouds must stay in it
    check: true                       # the open gripper (grasp and approach back-off) and the pads' travel onto their contacts must be seen free by some camera (false: unseen counts as free)
    bin_angle: 0.006981317007977318   # direction bins of each camera's nearest depth (0.4 deg), rad: at least the pixel pitch
    margin: 0.01                      # depth within this of an observed surface counts as at it (noise, nearest-of-bin), m
    travel_stop: 0.003                # a closing pad's travel must be seen empty up to this short of its contact, m (5 mm let a pad rise through a rod's hidden underside; docs/design.md)
    face_angle: 1.3962634015954636    # a pad may press only a face some camera saw from the pad's side, within this of the face's outward direction (80 deg), rad: no camera sees a part's underside (docs/design.md)
  contact_normals:                    # on fused clouds, a pad contact counts only where its normal is the same at two scales
    check: true                       # false: trust the cloud's normal as it is
    radii: [0.01, 0.02]               # PCA of the cloud points within each radius of the contact, m
    max_angle: 0.6981317007977318     # largest angle between the cloud's normal and those two, any two (40 deg), rad
  centre_tolerance: 0.0               # on fused clouds pairs must hold with the centre of gravity anywhere within this of its estimate, across gravity (the four corners of a square of this half-side are tested), m; 0: at the estimate only. A real object's mass need not be where its surface is; measured on opposite-camera captures, 2.5 mm already leaves no tray pair (docs/design.md). Where cameras on opposite sides show a lopsided object (its visible centroid over 2 cm from its footprint's middle), the estimate is that centroid and at least 1 cm is asked whatever this says

# The ROS node (`dagdiff node`). Optional section: every key defaults to the value shown.
node:
  name: dagdiff                       # ROS node name (-r __node:=NAME overrides)
  slop: 0.05                          # s: largest stamp difference of two clouds planned together
  camera_timeout: 1.0                 # s: a camera silent this long -> plan from the other alone, warn (one never
                                      # heard from: counted from the first cloud of either camera)
  grasps_topic: dual_grasps           # dagdiff_msgs/DualGraspArray, reliable, keep-last 10; relative names
                                      # resolve under the node's namespace (-r __ns:=/cell1 -> /cell1/dual_grasps)
  markers_topic: dual_grasps/markers  # visualization_msgs/MarkerArray of the top pairs' grippers
  object_topic: dual_grasps/object    # sensor_msgs/PointCloud2, the fused object cloud planned on
  marker_pairs: 3                     # pairs drawn as markers, best first
  mode: stream                        # stream: plan every cloud pair; on_request: only for plan_dual_grasps goals
  publish_arm_bases: true             # /tf_static also gets world -> each arm's PREFIX + URDF root link; false
                                      # when the arm driver's URDF already places the bases in world
