# Training data for the real-motion CPU proof, read by recipes/train-cpu-real.yaml: like
# recipes/train-cpu-data.yaml (4 of 2,000 sampled bodies a sequence, every 4th frame, 128 x 128
# IUV + face_id) on real motion capture, tested on sources it never trains on:
#   train: the CMU library's first two trials of every subject and the first take of every
#          Bandai content and style (../motion-corpora, docs/building.md "MOCA from real motion");
#   test:  the files of ../shared/data/motion that are neither CMU nor Bandai (Mixamo FBX,
#          Boxing_Toes, ...): split.test_groups picks their sources, whole.
# Dry run (2026-12-20): train 438 sequences (2 sources), 1,600 bodies, 37,084 frames; test 10
# sequences (Mixamo FBX, Boxing_Toes), 400 bodies, 704 frames; 18 inputs skipped (under 1 s,
# motionless, unknown skeleton, damaged). The shared copies of CMU and Bandai clips group
# with their corpora (train). Without the corpora the train side
# falls back to generated motion set 1 (recipes/train-cpu-data.yaml's 400 clips).
#   mocagen build recipes/train-cpu-real-data.yaml        # out/train-cpu-real
name: train-cpu-real
seed: 11
sources:
  corpus_root: ../motion-corpora
  optional_motions:
    - "{corpus_root}/cmu/*/*_0[12].fbx"
    - "{corpus_root}/bandai/Bandai-Namco-Research-Motiondataset-*/data/*_001.bvh"
  fallback_motions: ["builtin:synth:400:1"]
  motions: ["../shared/data/motion/**/*.bvh", "../shared/data/motion/**/*.fbx"]
  identities: {sample: 2000, seed: 11}
sampling:
  shapes_per_sequence: 4
  frame_stride: 4
  max_frames: 22
  min_clip_s: 1.0
  min_motion_deg: 1.0
  pose_offsets: 1.0            # train bodies only: rig habits at neck, shoulders, wrists (docs/retarget.md)
  camera: {per: clip}
split:
  train_fraction: 0.8          # of the bodies; the sequences follow test_groups
  order: shuffled
  group_by: source
  test_groups: ["other*"]      # sources outside CMU, Bandai and the generated sets
render:
  resolution: [128, 128]
  channels: [iuv, face_id]
output:
  dir: out/train-cpu-real
  shard_size_mb: 128
parallel:
  workers: 2
