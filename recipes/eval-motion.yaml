# An evaluation set from your own motion files: every sequence in the test split, rendered
# as recipes/train-cpu-real-data.yaml renders (128 x 128 IUV + face_id, every 4th frame, at
# most 22 a sequence, one camera a clip) with that recipe's test bodies (same seed, bodies and
# body split), so a checkpoint of the real-motion proof sees neither the motion nor the bodies.
#   mocagen build recipes/eval-motion.yaml --set 'sources.motions=["mine/**/*.bvh","mine/**/*.fbx"]' \
#       --set output.dir=out/eval-mine
#   mocagen evaluate runs/train-cpu-real/ckpt-last.pt out/eval-mine --per-joint
#   mocagen evaluate --baseline mean runs/train-cpu-real/ out/eval-mine
# The default motions are the files of ../shared/data/motion that are neither CMU nor Bandai
# clips: the build is then, array for array, the test split of recipes/train-cpu-real-data.yaml.
name: eval-motion
seed: 11
sources:
  motions: ["../shared/data/motion/*/misc/*.bvh", "../shared/data/motion/*/edge/*.bvh", "../shared/data/motion/**/*.fbx"]
  identities: {sample: 2000, seed: 11}
sampling:
  shapes_per_sequence: 4
  frame_stride: 4
  max_frames: 22
  min_clip_s: 1.0
  min_motion_deg: 1.0
  camera: {per: clip}
split:
  train_fraction: 0.8          # of the bodies: the test bodies are train-cpu-real-data.yaml's
  order: shuffled
  group_by: source
  test_groups: ["*"]           # every sequence in test: no train split
render:
  resolution: [128, 128]
  channels: [iuv, face_id]
output:
  dir: out/eval-motion
  shard_size_mb: 128
parallel:
  workers: 2
