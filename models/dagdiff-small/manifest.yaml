name: dagdiff-small
format: 1
created: '2026-12-13T12:07:17Z'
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
  sha256: b2c5ad58d2ea60d0093dbc8eb77f1791e3425591b4523e87afe477829a137c4c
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
  sha256: f8f44a24d5891b14cca753d6739d562a6ece30fa7a038dda25b7431d52ec1612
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
  code_revision: a0acd6842e1193c1660aabd4c4ff39f229d41656
  export_revision: a0acd6842e1193c1660aabd4c4ff39f229d41656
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
      steps: 0
      coll_steps: 150
      w_score: 1.0
      w_fc: 1.0
      w_sdf: 5.0
      w_coll: 1.0
      val_every: 1000
      ckpt_every: 250
      threads: 2
  steps:
    stage1: 250
    stage2: 150
  wall_time_s: 923.3
  final_train_losses:
    stage1: null
    stage2:
      coll_bce: 0.6477697491645813
      coll_acc: 0.60546875
  parameters: 178789
metrics:
  fc_accuracy: 0.5734751527729736
  fc_auc: 0.6104274887913862
  fc_positive_rate: 0.4265248477458954
  fc_bce: 0.6682311296463013
  fc_pairs: 34692
  collision_accuracy: 0.6493705341953045
  collision_auc: 0.6806923985246918
  collision_positive_rate: 0.6190881133079529
  collision_poses: 11756
  sdf_l1_model_units: 0.032180849462747574
  denoise_l1: 0.600192111066502
  denoise_l1_by_sigma:
    0.20-0.40: 0.680508553981781
    0.40-0.80: 0.5887183547019958
  denoise_l1_by_level:
    '0.2464': 0.6805084956728894
    '0.4071': 0.618395227452983
    '0.5040': 0.5965705682402072
    '0.5730': 0.5853517573812733
    '0.6251': 0.5823142716418142
    '0.6658': 0.5801769145157026
    '0.6982': 0.5811994581118874
    '0.7244': 0.5770201955152594
  val_content_hash: 3fbf2676d253705fc6cb7c1ae51903ce6e621478b82d1c0e139c47e349e21188
  val_pairs_per_object_denoising: 64
  val_collision_poses_per_object: 256
latency_ms:
  B32:
    median: 1.713
    p10: 1.5
    min: 1.373
  B64:
    median: 3.021
    p10: 2.833
    min: 2.651
  B128:
    median: 6.291
    p10: 5.809
    min: 5.488
  load_average_1min: 5.05
  threads: 1
  cpu_count: 2
export_checks:
  encoder_vs_torch: 1.60521649069512e-05
  energy_vs_torch: 2.0546203000046983e-07
  energy_vs_autograd: 2.0546203000046983e-07
  fc_logit_vs_torch: 3.003470435000883e-07
  fc_logit_vs_autograd: 3.003470435000883e-07
  collision_logit_vs_torch: 1.6087909485560136e-07
  collision_logit_vs_autograd: 1.6087909485560136e-07
  grad_energy_vs_torch: 1.536606499814762e-07
  grad_energy_vs_autograd: 7.68303249907381e-08
  grad_log_fc_vs_torch: 1.7835832222606882e-07
  grad_log_fc_vs_autograd: 2.2294790278258603e-07
  grad_log_free_vs_torch: 1.2818050002016707e-07
  grad_log_free_vs_autograd: 1.2818050002016707e-07
  finite_differences: pass
  tolerance: 0.001
  pass: true
