# The README's quickstart build (`make demo`): `mocagen build recipes/demo.yaml`.
# 8 built-in synthesized motions (mocagen motions synth) x 4 sampled bodies each,
# 224x224 IUV with full ground truth, split by sequence and identity.
name: demo
seed: 2019
sources:
  motion_manifest: manifests/demo_motions.json   # the 8 built-in clips, each with its sha256
  identities: manifests/demo_identities.json    # spec: 16 bodies of the shipped population, seed 1
sampling:
  shapes_per_sequence: 4
  frame_stride: 1
split:
  lists: manifests/demo_split.json   # 7 train / 1 test sequences, 12 train / 4 test bodies (sha256 per sequence)
render:
  resolution: [224, 224]
  channels: [iuv]
output:
  dir: out/demo
  shard_size_mb: 8
parallel:
  workers: 2
