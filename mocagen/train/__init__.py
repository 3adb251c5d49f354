"""The companion DenseRaC trainer (PyTorch). A leaf package: nothing else in mocagen
imports it; the CLI imports it inside its commands.

Modules: ``rotations_torch`` (6-D <-> matrix), ``body_torch`` (FK + LBS), ``backbone``
(ResNet-50/18, tiny CNN), ``model`` (DenseRaC regressor + discriminators), ``render_torch``
(soft IUV / part-mask splatting), ``data`` (torch Dataset + augmentation), ``losses``,
``trainer`` (config, loop, checkpoints), ``evaluate`` (metrics), ``match`` (DensePose
correspondences; numpy + scipy only), ``corrupt`` and ``densepose_grid`` (DensePose-like
corruption of IUV frames; numpy + OpenCV only).
"""
