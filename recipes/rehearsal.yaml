# MOCA-sized rehearsal on the project's own motions (docs/building.md, "Building MOCA at full size"): recipes/full.yaml with its
# sampling, split sizes (2,446 sequences -> 2,201 train / 245 test; 2,781 bodies -> 2,502 /
# 279), resolution and channels, pointed at 2,446 generated clips (generated motion set 2019,
# mocagen motions synth --n 2446 --seed 2019), written on first use into
# $MOCAGEN_CACHE/synth/v1-seed2019/ (about 1 minute, ~130 MB).
#   mocagen build recipes/rehearsal.yaml
# A small slice: --set sources.motions=builtin:synth:40:2019 --set sources.identities.sample=64
name: moca-rehearsal
seed: 2019
strict: false
sources:
  motions: ["builtin:synth:2446:2019"]   # sequence ids: synth-2019-00000.bvh ...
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
  dir: out/moca-rehearsal
  shard_size_mb: 512
  compression: {codec: zstd, level: 3, chunk_frames: 16}
parallel:
  workers: 0                 # one per CPU
  backend: local
