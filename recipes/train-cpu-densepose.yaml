# The CPU learning proof (recipes/train-cpu.yaml: same data, same settings, the reasons are
# there) trained on DensePose-like input: half the training frames go through the
# DensePose-like corruption (augment.densepose, docs/predict.md), the other half stay clean;
# half of all frames are then cropped as mocagen predict crops, on the visible person
# (augment.recrop: a person cut below the hips read 146 -> 99 mm PA-MPJPE at rgr_pose 20,
# clean and corrupted frames unchanged; 86 mm with the shipped settings, docs/results.md).
#   mocagen build recipes/train-cpu-data.yaml                # out/train-cpu, ~4 min
#   mocagen train recipes/train-cpu-densepose.yaml           # runs/train-cpu-densepose
#   mocagen evaluate runs/train-cpu-densepose/ckpt-last.pt --corrupt densepose
data:
  dataset: out/train-cpu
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
  dir: runs/train-cpu-densepose
  checkpoint_every: 250
  log_every: 25
device: cpu
