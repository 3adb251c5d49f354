# Training data for the CPU learning proof (README "Does it learn?"), read by
# recipes/train-cpu.yaml: 400 generated motions (mocagen motions synth --n 400 --seed 1)
# plus the real motion files of ../shared/data/motion when they are there (run from the
# repository root; point it at your own with --set sources.optional_motions='DIR/**/*.bvh'),
# 2 of 200 sampled bodies per sequence, every 2nd frame, at most 60 frames a sequence,
# 128 x 128 IUV + face_id (the dense correspondences), split 80/20 by sequence and by body.
# About 40,000 frames (32,000 train), 640 MB, 4 minutes on 2 cores.
name: train-cpu
seed: 11
sources:
  motions: ["builtin:synth:400:1"]
  optional_motions: ["../shared/data/motion/**/*.bvh", "../shared/data/motion/**/*.fbx"]
  identities: {sample: 200, seed: 11}
sampling:
  shapes_per_sequence: 2
  frame_stride: 2
  max_frames: 60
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
