# The real-motion CPU proof: recipes/train-cpu.yaml (same model, losses and 2,000 steps, about
# 40 minutes on 2 cores) on
# recipes/train-cpu-real-data.yaml (CMU + Bandai train, held-out sources as test):
#   mocagen build recipes/train-cpu-real-data.yaml    # out/train-cpu-real
#   mocagen train recipes/train-cpu-real.yaml         # runs/train-cpu-real
#   mocagen evaluate runs/train-cpu-real/ --curve --max-frames 512 --baseline mean
# Why these settings (docs/training.md, "Why these settings"; measured: docs/results.md):
# - backbone small + encoding onehot: a 6.4 M-parameter CNN whose 4 x 4 map is flattened, not
#   averaged, fed the parts as 25 one-hot channels + U, V + pixel coordinates. ResNet-50 from
#   scratch costs ~8x more per step on this CPU; the averaged tiny CNN learned only the root.
# - part_stats: each part's (U, V) -> image affine fit joins the feature. A shape component
#   moves the silhouette by under a pixel at 128 px; the fit over all of a part's pixels
#   resolves that (probe on these shards: an MLP on them alone reaches 0.69 of the mean's
#   beta error, part areas 0.95), the CNN alone did not (beta 1.00 of the mean).
# - 128 px input, 64 px render grid (128 / 64 is whole: part masks are 2 x 2 block means; the
#   soft render of the true body matches its hard render at IoU 0.96, part IoU 0.73).
# - lr 1e-3 with a cosine decay: the paper's 1e-5 fine-tunes a pretrained ResNet-50 at batch
#   128; from scratch at batch 32 it moves nothing in 2,000 steps.
# - rgr_pose 200: L_rgr's rotation part is a mean over 58 joints, 28 of
#   them fingers that barely move; without the weight beta's error (~1 per coefficient)
#   drowns it. On motion sources it never saw (the test split), 20 / 60 / 200 / 600 gave
#   PA-MPJPE 91.5 / 89.0 / 87.1 / 87.3 mm and body-23 16.5 / 15.9 / 15.6 / 15.5 deg (MPJPE
#   141.0 / 133.3 / 139.6 / 146.8, beta10 0.70 / 0.69 / 0.72 / 0.81; docs/results.md; train
#   bodies as retargeted).
# - flip_test: evaluate and predict average with the mirrored prediction: 136.3 / 85.3 mm
#   MPJPE / PA-MPJPE, body-23 15.5 deg on the same frames; 135.4 / 84.9 mm, 15.3 deg on the
#   data's joint offsets (sampling.pose_offsets: 1, docs/retarget.md), with the regressor's
#   rotations.
# - pose_reader stats: a second pose reader, an MLP from the part statistics alone, trained
#   beside the regressor, gives every joint rotation but the root's at evaluation. On held-out
#   clips of the training sources (CMU trial 03, Bandai take 002) it read MPJPE / PA-MPJPE
#   95.7 / 51.8 mm, body-23 8.2 deg against the regressor's 106.6 / 62.4 mm, 9.1 deg (the
#   chordal mean of the two: 98.3 / 54.1, 8.3); on the unseen sources of the test split
#   118.1 / 71.1 mm, 14.0 deg against 136.2 / 85.2 mm, 15.3 deg (docs/results.md).
# - stats_readers 8: that reader is eight MLPs from their own initial weights, averaged. Held-out
#   clips 89.4 / 49.4 mm, 8.0 deg against 91.8 / 51.7 mm, 8.2 deg for one of the eight alone;
#   unseen sources 111.2 / 68.4 mm, 13.9 deg against 113.2 / 69.6 mm, 14.0 deg (docs/results.md).
# - stats_fit quadratic: the part statistics add each part's second-order (U, V) -> image fit,
#   how its chart bends in the image (a limb's roll, its slant). Held-out clips 85.0 / 46.3 mm,
#   7.5 deg against 89.4 / 49.4 mm, 7.95 deg with the affine fit alone; unseen sources 107.6 /
#   67.3 mm, 13.2 deg against 111.2 / 68.4 mm, 13.9 deg (docs/results.md).
# - rgr_shape 50: beta's part of L_rgr is a mean over 50 coefficients; at 5 beta moved 4% of
#   the way in 400 steps, at 50 19% (pose 3-7% worse at that length).
# - adv 0.1, lr_discriminator 1e-3, disc_r1 1: HMR's per-joint discriminators, learning as
#   fast as the generator, with an R1 penalty so D does not saturate; at 0.01 / 1e-4 the
#   prior was too weak to hold the joints that 2-D terms leave free (docs/results.md, ablation).
data:
  dataset: out/train-cpu-real
  batch_size: 32
  workers: 1
  input_res: 128
  render_res: 64
  correspondences: 256
model:
  backbone: small
  encoding: onehot
  dropout: 0.1
  part_stats: true
  pose_reader: stats   # joint rotations from the part-statistics reader (docs/training.md, "Model")
  stats_readers: 8     # that reader as the mean of eight MLPs
  stats_fit: quadratic # the statistics with each part's second-order fit (docs/training.md, "Model")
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
  dir: runs/train-cpu-real
  checkpoint_every: 250
  log_every: 25
device: cpu
