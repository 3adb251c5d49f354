# Tiny build for tests and for developing readers/trainers (no anny needed):
# 8 built-in motions x 2 random-shape bodies, 16 frames each (stride 2), all channels.
name: smoke
seed: 7
sources:
  motions: builtin:synth
  identities: {random: 8, seed: 3}     # N(0, 1) betas
sampling:
  shapes_per_sequence: 2
  frame_stride: 2
  max_frames: 16
split:
  train_fraction: 0.9         # 7 train sequences, 1 test
  train_identities: 6         # 6 train bodies, 2 test
render:
  resolution: [224, 224]
  channels: [iuv, depth, face_id]
output:
  dir: out/smoke
  shard_size_mb: 4
parallel:
  workers: 2
