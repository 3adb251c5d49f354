# MOCA (DenseRaC, Xu et al. ICCV 2019): Mixamo sequences x 8 body shapes, one random
# camera per sequence, 224x224 IUV, split 90/10 by sequence AND by identity
# (2,446 sequences -> 2,201 train / 245 test; 2,781 bodies -> 2,502 train / 279 test).
# Point it at your Mixamo download:
#   mocagen build recipes/full.yaml --set sources.motions='/data/mixamo/**/*.fbx'
# Multi-machine: start a dask scheduler and workers (docs/building.md, "Parallel and distributed builds") and add
#   --scheduler tcp://HOST:8786     (output.dir must be on storage every worker sees)
name: moca
seed: 2019
strict: false
sources:
  motions: ["~/mixamo/**/*.fbx"]    # sequence ids: paths relative to the files' common parent
  identities: {sample: 2781, seed: 2019}
  joint_map: auto
sampling:
  shapes_per_sequence: 8
  frame_stride: 1
  camera:
    azimuth_deg: [-180, 180]
    elevation_deg: [-10, 30]
    distance_m: [3.0, 8.0]
    fov_deg: [30, 60]
    roll_deg: 0
    per: sequence            # one camera per sequence, shared by its 8 bodies
split:
  train_fraction: 0.9
  order: given
render:
  resolution: [224, 224]
  channels: [iuv]
output:
  dir: out/moca
  shard_size_mb: 512
  compression: {codec: zstd, level: 3, chunk_frames: 16}
parallel:
  workers: 0                 # one per CPU
  backend: local
