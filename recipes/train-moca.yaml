# DenseRaC at paper scale (Xu et al., ICCV 2019, sec. 5): ResNet-50 from ImageNet, batch 128,
# Adam 1e-5 (generator) / 1e-4 (discriminators), 30 epochs, on the MOCA build of
# recipes/full.yaml (output.dir out/moca). For one GPU; a CPU would take months.
#   mocagen build recipes/full.yaml --set sources.motions='/data/mixamo/**/*.fbx'
#   mocagen train recipes/train-moca.yaml
# model.pretrained: imagenet reads torchvision's resnet50 file from the torch hub cache
# (python -c "import torch; print(torch.hub.get_dir())"/checkpoints/resnet50-11ad3fa6.pth or
# resnet50-0676ba61.pth) and never downloads it; use none to start from random weights.
data:
  dataset: out/moca
  split: train
  eval_split: test
  batch_size: 128
  workers: 8            # DataLoader processes: about half the cores of a one-GPU machine
  input_res: 224
  render_res: 56
  correspondences: 256  # used when the build stores face_id (full.yaml stores iuv only: joints then)
  pin_memory: auto      # page-locked batches on CUDA
augment:
  enabled: true
  flip_prob: 0.5
  scale: 0.1
  translate: 0.1
  occlusion_prob: 0.3
  occlusion_max: 0.4
model:
  backbone: resnet50
  pretrained: imagenet
  iterations: 3
  hidden: 1024
  channels_last: auto   # NHWC convolutions on CUDA
  flip_test: true       # evaluate and predict average with the mirrored prediction (docs/training.md)
render:
  samples: 8192
  sigma: 0.6
  radius: 2
  gamma: 0.02
optim:
  lr_generator: 1.0e-5
  lr_discriminator: 1.0e-4
  epochs: 30
  seed: 0
  amp: auto             # bf16 autocast on GPUs that support it, else fp16 + GradScaler
output:
  dir: runs/moca
  checkpoint_every: 5000
  log_every: 50
device: auto
