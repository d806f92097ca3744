name: dagdiff-small
format: 1
created: '2026-12-13T23:24:30Z'
exporter: dagdiff_train 0.1.0, torch 2.15.0+cu132, opset 20
scale: 2.0
units: model units = (p - centroid) * scale, p in metres; centroid = mean of the cloud's points
points: 512
plane_extent: 1.5
plane_res: 32
plane_channels: 16
planes: planes[0, k] for k = xy, xz, yz with (u, v) = (x, y), (x, z), (y, z); cell (iv, iu) covers u in [-e + iu*2e/R,
  -e + (iu+1)*2e/R) (e = plane_extent, R = plane_res), same for v; bilinear between cell centres, zero outside
grippers:
- arm: xarm7
  model: xArm Gripper
  query_points:
  - - 0.016
    - -0.0485
    - 0.0125
  - - -0.016
    - 0.014167
    - 0.0125
  - - 0.016
    - 0.014167
    - 0.0125
  - - -0.016
    - 0.0485
    - 0.0125
  - - -0.016
    - -0.0485
    - 0.0
  - - -0.016
    - -0.014167
    - 0.0
  - - 0.016
    - -0.014167
    - 0.0
  - - 0.016
    - 0.0485
    - 0.0
  - - -0.016
    - -0.0485
    - -0.0425
  - - 0.016
    - -0.0485
    - -0.0425
  - - -0.016
    - -0.014167
    - -0.0425
  - - 0.016
    - -0.014167
    - -0.0425
  - - -0.016
    - 0.014167
    - -0.0425
  - - 0.016
    - 0.014167
    - -0.0425
  - - -0.016
    - 0.0485
    - -0.0425
  - - 0.016
    - 0.0485
    - -0.0425
  data_query_points: 24
- arm: lite6
  model: Lite 6 gripper
  query_points:
  - - -0.0075
    - -0.026
    - 0.0075
  - - -0.0075
    - -0.007333
    - 0.0075
  - - 0.0075
    - -0.007333
    - 0.0075
  - - 0.0075
    - 0.026
    - 0.0075
  - - 0.0075
    - -0.026
    - 0.0
  - - -0.0075
    - 0.007333
    - 0.0
  - - 0.0075
    - 0.007333
    - 0.0
  - - -0.0075
    - 0.026
    - 0.0
  - - -0.0075
    - -0.026
    - -0.0155
  - - 0.0075
    - -0.026
    - -0.0155
  - - -0.0075
    - -0.007333
    - -0.0155
  - - 0.0075
    - -0.007333
    - -0.0155
  - - -0.0075
    - 0.007333
    - -0.0155
  - - 0.0075
    - 0.007333
    - -0.0155
  - - -0.0075
    - 0.026
    - -0.0155
  - - 0.0075
    - 0.026
    - -0.0155
  data_query_points: 24
sigma:
  formula: sqrt((s^(2t) - 1) / (2 ln s))
  s: 0.5
  min_t: 0.001
  max_t: 1.0
  sigma_min: 0.031612
  sigma_max: 0.735534
  units: model units for translations, radians for rotation vectors (the same sigma for both)
chart: 'pairs[b] = (t1, w1, t2, w2): TCP translation (model units) and rotation vector log R per gripper, first
  gripper then second; gradients are with respect to the left perturbation t <- t + dt, R <- Exp(dw) R at zero,
  translations per model unit'
energy: 'energy = E_net / sigma with E ~ -log p_sigma(pair | cloud) up to a constant; -grad_energy approximates
  the score of the noised pair distribution (for noise eps in the chart: -eps / sigma^2). Trained by denoising score
  matching, L1(sigma * grad_energy, eps / sigma).'
heads:
  fc_logit: logit of p(force closure | pair, cloud); trained on clean pairs at sigma_min and on pairs noised at
    log-uniform sigma with the clean label
  collision_logit: per gripper, logit of p(gripper opened at max opening intersects the object); noise-free poses;
    sigma not used
  grad_log_fc: gradient of log sigmoid(fc_logit)
  grad_log_free: gradient of sum over grippers of log sigmoid(-collision_logit)
encoder:
  file: encoder.onnx
  sha256: c0a91070f780825eccaba7fc42465bd358174d1744884c68b73a2ea55d401f29
  inputs:
  - name: points
    dtype: float32
    shape:
    - 1
    - 512
    - 3
  outputs:
  - name: planes
    dtype: float32
    shape:
    - 1
    - 3
    - 16
    - 32
    - 32
step:
  file: step.onnx
  sha256: f8420c92e1239e035650a93ae7c09da26a7d5c1d310808cdbd129794082e9546
  inputs:
  - name: planes
    dtype: float32
    shape:
    - 1
    - 3
    - 16
    - 32
    - 32
  - name: pairs
    dtype: float32
    shape:
    - B
    - 12
  - name: sigma
    dtype: float32
    shape:
    - B
  outputs:
  - name: energy
    dtype: float32
    shape:
    - B
  - name: fc_logit
    dtype: float32
    shape:
    - B
  - name: collision_logit
    dtype: float32
    shape:
    - B
    - 2
  - name: grad_energy
    dtype: float32
    shape:
    - B
    - 12
  - name: grad_log_fc
    dtype: float32
    shape:
    - B
    - 12
  - name: grad_log_free
    dtype: float32
    shape:
    - B
    - 12
training:
  data:
    train:
      content_hash: e4592f7ae443d7ab4991f92c144b5802eb998d26665f91ddc1611bb5858af70f
      path: /work/data/train
      generator: dagdiff 0.1.0
      objects: 288
      pairs: 195286
      pairs_passing: 82802
      collision: 174490
      collision_positive: 107094
      sdf: 589824
      families:
      - bar
      - basin
      - bucket
      - crate
      - drone_frame
      - ironing_board
      - monitor
      - saucepan
      - stool
      - table
      - tote_box
      - tray
    val:
      content_hash: 3fbf2676d253705fc6cb7c1ae51903ce6e621478b82d1c0e139c47e349e21188
      path: /work/data/val
      objects: 48
      pairs: 34692
      pairs_passing: 14797
      collision: 29810
      collision_positive: 18368
      sdf: 98304
      families:
      - bar
      - basin
      - bucket
      - crate
      - drone_frame
      - ironing_board
      - monitor
      - saucepan
      - stool
      - table
      - tote_box
      - tray
  code_revision: ba394e0ed80de1d70e8bee096ed087a6e5909886
  export_revision: 155f7a3bae36ad488a87d01af15ad3198074b69e
  config:
    name: dagdiff-small
    scale: 2.0
    points: 512
    sigma:
      s: 0.5
      min_t: 0.001
    model:
      plane_extent: 1.5
      plane_res: 32
      plane_channels: 16
      query_per_gripper: 16
      vn_hidden: 32
      vn_edge: 8
      vn_blocks: 2
      vn_out: 16
      knn: 16
      unet_filters:
      - 16
      - 32
      - 32
      point_hidden: []
      point_dim: 8
      point_time: false
      time_features: 16
      fourier_scale: 1.0
      trunk:
      - 128
      - 128
      energy_head:
      - 64
      fc_head:
      - 64
      coll_point_hidden: []
      coll_point_dim: 4
      coll_head:
      - 32
      sdf_head:
      - 64
      - 64
    train:
      seed: 0
      objects_per_batch: 4
      pairs_per_object: 64
      fc_pairs_per_object: 32
      coll_per_object: 64
      sdf_per_object: 256
      lr: 0.001
      lr_final: 0.0001
      weight_decay: 0.0
      grad_clip: 5.0
      steps: 8000
      coll_steps: 2000
      noise_sampling: mixed
      denoise_pairs: force_closure
      w_score: 1.0
      w_fc: 1.0
      w_sdf: 5.0
      w_coll: 1.0
      val_every: 2000
      ckpt_every: 250
      threads: 2
  steps:
    stage1: 8000
    stage2: 2000
  wall_time_s: 1408.5
  final_train_losses:
    stage1:
      score_l1: 0.5441088676452637
      fc_bce: 0.2894517481327057
      sdf_l1: 0.012429215013980865
      fc_acc_clean: 0.8813559412956238
      total: 0.8957066535949707
    stage2:
      coll_bce: 0.4494318664073944
      coll_acc: 0.78125
  parameters: 178789
metrics:
  fc_accuracy: 0.9136688573734578
  fc_auc: 0.9603639863490258
  fc_positive_rate: 0.4265248477458954
  fc_bce: 0.22421474754810333
  fc_pairs: 34692
  collision_accuracy: 0.8055634134842056
  collision_auc: 0.8796087780186197
  collision_positive_rate: 0.6131070256233215
  collision_poses: 21210
  sdf_l1_model_units: 0.01488442998379469
  denoise_l1: 0.666637778201181
  denoise_l1_by_sigma:
    0.00-0.05: 0.7590639591217041
    0.05-0.10: 0.7183829545974731
    0.10-0.20: 0.6763038635253906
    0.20-0.40: 0.6169935464859009
    0.40-0.80: 0.5524390935897827
  denoise_l1_by_level:
    '0.0316': 0.782384376163068
    '0.0496': 0.7461602454600127
    '0.0777': 0.7232711807541226
    '0.1218': 0.6948933588421863
    '0.1909': 0.66336012016172
    '0.2993': 0.6178463490112968
    '0.4692': 0.568159233616746
    '0.7355': 0.5370273616002954
  denoise_cosine_by_level:
    '0.0316': 0.30694812536239624
    '0.0496': 0.36135703325271606
    '0.0777': 0.3969641923904419
    '0.1218': 0.4288749694824219
    '0.1909': 0.4795864224433899
    '0.2993': 0.5446388125419617
    '0.4692': 0.60871821641922
    '0.7355': 0.6499370336532593
  val_content_hash: 3fbf2676d253705fc6cb7c1ae51903ce6e621478b82d1c0e139c47e349e21188
  val_pairs_per_object_denoising: 256
  val_collision_poses_per_object: 512
latency_ms:
  B32:
    median: 1.575
    p10: 1.423
    min: 1.316
  B64:
    median: 2.578
    p10: 2.48
    min: 2.44
  B128:
    median: 5.199
    p10: 5.0
    min: 4.871
  load_average_1min: 1.12
  threads: 1
  cpu_count: 2
export_checks:
  encoder_vs_torch: 3.0957004847866957e-06
  energy_vs_torch: 1.910497764908665e-07
  energy_vs_autograd: 1.910497764908665e-07
  fc_logit_vs_torch: 3.872512624633188e-07
  fc_logit_vs_autograd: 3.872512624633188e-07
  collision_logit_vs_torch: 6.151085649841508e-07
  collision_logit_vs_autograd: 6.151085649841508e-07
  grad_energy_vs_torch: 5.200151220397489e-07
  grad_energy_vs_autograd: 5.200151220397489e-07
  grad_log_fc_vs_torch: 4.1669746755447676e-07
  grad_log_fc_vs_autograd: 4.1669746755447676e-07
  grad_log_free_vs_torch: 3.939858584029271e-07
  grad_log_free_vs_autograd: 3.939858842737382e-07
  finite_differences: pass
  tolerance: 0.001
  pass: true
