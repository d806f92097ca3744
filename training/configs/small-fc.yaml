# small-mixed.yaml with the denoising pairs drawn from the force-closure pairs only
# (denoise_pairs: force_closure); the force-closure head still trains on both classes.
# CPU-sized model: one sampler step at B = 64 (forward + three gradients) within ~2 ms in
# onnxruntime with one thread on the 2-core dev machine (measured: see models/dagdiff-small).
name: dagdiff-small
scale: 2.0            # model units per metre (1 unit = 0.5 m)
points: 512           # cloud points the encoder takes (the sampler subsamples the cloud to this)
sigma: {s: 0.5, min_t: 0.001}
model:
  plane_extent: 1.5   # half-width of the tri-plane square, model units (0.75 m)
  plane_res: 32
  plane_channels: 16
  query_per_gripper: 16  # farthest-point subset of the data manifest's query points
  vn_hidden: 32
  vn_edge: 8          # VN channels on the k-NN edges (before pooling)
  vn_blocks: 2
  vn_out: 16          # vector channels out -> 48 scalars scattered
  knn: 16
  unet_filters: [16, 32, 32]
  point_hidden: []    # per-query-point net phi: (C + 3) -> point_dim
  point_dim: 8
  point_time: false
  time_features: 16   # Gaussian Fourier features of log sigma (x2 for sin, cos)
  fourier_scale: 1.0
  trunk: [128, 128]
  energy_head: [64]
  fc_head: [64]
  coll_point_hidden: []
  coll_point_dim: 4
  coll_head: [32]
  sdf_head: [64, 64]
train:
  seed: 0
  objects_per_batch: 4
  pairs_per_object: 64
  fc_pairs_per_object: 32
  coll_per_object: 64
  sdf_per_object: 256
  lr: 1.0e-3
  lr_final: 1.0e-4
  weight_decay: 0.0
  grad_clip: 5.0
  steps: 6000
  coll_steps: 1500
  noise_sampling: mixed  # uniform_t (default) or mixed: half the denoising pairs at log-uniform sigma
  denoise_pairs: force_closure  # all (default, the paper's code) or force_closure: what the energy models
  w_score: 1.0
  w_fc: 1.0
  w_sdf: 5.0
  w_coll: 1.0
  val_every: 250
  ckpt_every: 250
  threads: 2
