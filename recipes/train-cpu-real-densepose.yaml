# The real-motion CPU proof (recipes/train-cpu-real.yaml: same data, same settings but the
# affine part statistics, the reasons are there) trained for mocagen predict, as
# recipes/train-cpu-densepose.yaml is for the synthetic-motion proof: half the training
# frames get the DensePose-like corruption (augment.densepose), half are cropped as predict
# crops, on the visible person (augment.recrop). On its test sources it reads clean frames a
# little worse than train-cpu-real (PA-MPJPE 73.5 / 67.3 mm), corrupted ones better (83.7 /
# 94.8 mm), and real DensePose output about as well as train-cpu-densepose (docs/results.md,
# "Predicting on DensePose output").
#   mocagen build recipes/train-cpu-real-data.yaml     # out/train-cpu-real
#   mocagen train recipes/train-cpu-real-densepose.yaml  # runs/train-cpu-real-densepose
data:
  dataset: out/train-cpu-real
  batch_size: 32
  workers: 1
  input_res: 128
  render_res: 64
  correspondences: 256
augment:
  densepose: 0.5
  recrop: 0.5
model:
  backbone: small
  encoding: onehot
  dropout: 0.1
  part_stats: true
  pose_reader: stats   # as recipes/train-cpu-real.yaml
  stats_readers: 8
  stats_fit: affine   # the quadratic fit reads real DensePose estimates worse (docs/results.md)
  flip_test: true   # evaluate and predict average with the mirrored prediction (docs/training.md)
render:
  samples: 8192
loss:
  rpj: 1.0
  msk: 0.05
  adv: 0.1
  rec: 10.0
  rgr: 1.0
  rgr_pose: 200.0
  rgr_shape: 50.0
optim:
  lr_generator: 1.0e-3
  lr_discriminator: 1.0e-3
  schedule: cosine
  warmup_steps: 50
  disc_r1: 1.0
  steps: 2000
  seed: 0
output:
  dir: runs/train-cpu-real-densepose
  checkpoint_every: 250
  log_every: 25
device: cpu
