# Training data for the CPU learning proof (docs/training.md, "The CPU proof"), read by
# recipes/train-cpu.yaml: 400 generated motions (mocagen motions synth --n 400 --seed 1)
# plus the real motion files of ../shared/data/motion when they are there (run from the
# repository root; point it at your own with --set sources.optional_motions='DIR/**/*.bvh'),
# 4 of 2,000 sampled bodies per sequence, every 4th frame, at most 30 frames a sequence,
# 128 x 128 IUV + face_id (the dense correspondences), split 80/20 by sequence and by body.
# About 40,700 frames (32,400 train: 1,354 bodies; 8,300 test: 336 bodies), 670 MB. Many bodies, few frames each: shape is learned from how bodies
# differ, and with 2 bodies a sequence of 200 (160 in train) a regressor of 10 shape
# coefficients sees 160 distinct targets and fits them instead (docs/training.md, "Why these settings").
name: train-cpu
seed: 11
sources:
  motions: ["builtin:synth:400:1"]
  optional_motions: ["../shared/data/motion/**/*.bvh", "../shared/data/motion/**/*.fbx"]
  identities: {sample: 2000, seed: 11}
sampling:
  shapes_per_sequence: 4
  frame_stride: 4
  max_frames: 30
  camera: {per: clip}
split:
  train_fraction: 0.8
  order: shuffled
render:
  resolution: [128, 128]
  channels: [iuv, face_id]
output:
  dir: out/train-cpu
  shard_size_mb: 128
parallel:
  workers: 2
