# MOCA's size from real motion capture (recipes/full.yaml's sampling, cameras, split sizes,
# resolution and channels; 8 bodies a sequence): the CMU Graphics Lab library (the "Huge
# FBX Mocap Library" conversion, Daz/Poser rig, 2,534 clips; "can be used for any purpose")
# and the Bandai-Namco Research Motiondataset (3,077 BVH, CC BY-NC 4.0: non-commercial) kept
# outside the repository, as docs/building.md ("MOCA from real motion") lays out:
#   ../motion-corpora/cmu/<subject>/<trial>.fbx
#   ../motion-corpora/bandai/Bandai-Namco-Research-Motiondataset-{1,2}/data/*.bvh
#   mocagen build recipes/moca-real.yaml                               # run from the repository root
#   mocagen build recipes/moca-real.yaml --set sources.corpus_root=/data/corpora
# Split by content (CMU: a subject's trials; Bandai: one action in every style), so no
# near-duplicate motion sits on both sides. Clips under 1 s or without motion are skipped,
# one line each. Clips are cut to 150 frames (5 s; MOCA's are 60-200). Without either
# corpus the build falls back to generated motion set 2019 (recipes/rehearsal.yaml's clips).
# A slice: --set "sources.optional_motions=['{corpus_root}/cmu/0[1-2]/*.fbx']"
name: moca-real
seed: 2019
strict: false
sources:
  corpus_root: ../motion-corpora
  optional_motions:
    - "{corpus_root}/cmu/*/*.fbx"
    - "{corpus_root}/bandai/Bandai-Namco-Research-Motiondataset-*/data/*.bvh"
  fallback_motions: ["builtin:synth:2446:2019"]   # used only when neither corpus is there
  motions: []
  identities: {sample: 2781, seed: 2019}
  joint_map: auto                                 # cmu_daz and bandai, detected per file
sampling:
  shapes_per_sequence: 8
  frame_stride: 1
  max_frames: 150
  min_clip_s: 1.0
  min_motion_deg: 1.0
  camera:
    azimuth_deg: [-180, 180]
    elevation_deg: [-10, 30]
    distance_m: [3.0, 8.0]
    fov_deg: [30, 60]
    roll_deg: 0
    per: sequence            # one camera per sequence, shared by its 8 bodies
split:
  train_fraction: 0.9
  order: shuffled           # seeded; groups in name order would put only CMU's last subjects in test
  group_by: content
render:
  resolution: [224, 224]
  channels: [iuv]
output:
  dir: out/moca-real
  shard_size_mb: 512
  compression: {codec: zstd, level: 3, chunk_frames: 16}
parallel:
  workers: 0                 # one per CPU
  backend: local
