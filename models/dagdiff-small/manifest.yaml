name: dagdiff-small
format: 1
created: '2026-12-13T18:33:54Z'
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
  sha256: dd0f22ab6fda1307d30c2ab0810d721d557f3760cb4b2fe433b5132e142988bd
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
  sha256: c175609bd6fd8bf42f24514c28ac414d6766ec9b059601c043eba0bcc2f4b973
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
  code_revision: e62d445281cdd0018f2db714d13d31657e22641b
  export_revision: a79a427c029bde0194f0c40d6fdfc8487afac907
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
      steps: 3000
      coll_steps: 1000
      noise_sampling: mixed
      w_score: 1.0
      w_fc: 1.0
      w_sdf: 5.0
      w_coll: 1.0
      val_every: 1000
      ckpt_every: 250
      threads: 2
  steps:
    stage1: 3000
    stage2: 1000
  wall_time_s: 647.0
  final_train_losses:
    stage1:
      score_l1: 0.564303457736969
      fc_bce: 0.28528672456741333
      sdf_l1: 0.01537635363638401
      fc_acc_clean: 0.9838709831237793
      total: 0.9264719486236572
    stage2:
      coll_bce: 0.31560346484184265
      coll_acc: 0.8828125
  parameters: 178789
metrics:
  fc_accuracy: 0.9036665513663092
  fc_auc: 0.9546566439408027
  fc_positive_rate: 0.4265248477458954
  fc_bce: 0.24891939759254456
  fc_pairs: 34692
  collision_accuracy: 0.7893917963224893
  collision_auc: 0.8620492050553372
  collision_positive_rate: 0.6131070256233215
  collision_poses: 21210
  sdf_l1_model_units: 0.01628907024860382
  denoise_l1: 0.6276187869193761
  denoise_l1_by_sigma:
    0.00-0.05: 0.6926597952842712
    0.05-0.10: 0.6525446176528931
    0.10-0.20: 0.6355752944946289
    0.20-0.40: 0.6068425178527832
    0.40-0.80: 0.552573025226593
  denoise_l1_by_level:
    '0.0316': 0.7126860864784407
    '0.0496': 0.6733497536700704
    '0.0777': 0.6528067886829376
    '0.1218': 0.6392354330290919
    '0.1909': 0.631365620571634
    '0.2993': 0.6064248979091644
    '0.4692': 0.565760129171869
    '0.7355': 0.5393215858418009
  denoise_cosine_by_level:
    '0.0316': 0.39413154125213623
    '0.0496': 0.4567011892795563
    '0.0777': 0.48492711782455444
    '0.1218': 0.49246707558631897
    '0.1909': 0.5117632746696472
    '0.2993': 0.5565205216407776
    '0.4692': 0.6112271547317505
    '0.7355': 0.6487483382225037
  val_content_hash: 3fbf2676d253705fc6cb7c1ae51903ce6e621478b82d1c0e139c47e349e21188
  val_pairs_per_object_denoising: 256
  val_collision_poses_per_object: 512
latency_ms:
  B32:
    median: 1.507
    p10: 1.417
    min: 1.369
  B64:
    median: 2.731
    p10: 2.615
    min: 2.469
  B128:
    median: 5.236
    p10: 5.078
    min: 4.904
  load_average_1min: 0.72
  threads: 1
  cpu_count: 2
export_checks:
  encoder_vs_torch: 4.457864865200076e-05
  energy_vs_torch: 1.2529741691230704e-07
  energy_vs_autograd: 1.2529741691230704e-07
  fc_logit_vs_torch: 1.7939465784236304e-07
  fc_logit_vs_autograd: 1.7939465784236304e-07
  collision_logit_vs_torch: 1.2182940091654694e-06
  collision_logit_vs_autograd: 1.2182940091654694e-06
  grad_energy_vs_torch: 3.0255803743913666e-07
  grad_energy_vs_autograd: 2.420464445979288e-07
  grad_log_fc_vs_torch: 2.734097365703264e-07
  grad_log_fc_vs_autograd: 3.0378859618925155e-07
  grad_log_free_vs_torch: 1.5633083199659616e-06
  grad_log_free_vs_autograd: 1.5633083199659616e-06
  finite_differences: pass
  tolerance: 0.001
  pass: true
