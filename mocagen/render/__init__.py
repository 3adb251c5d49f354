"""Off-screen rasterization of posed bodies into DensePose IUV frames.

Modules (none imports OpenGL at import time; the context is created on first use):

* ``platforms``: EGL / OSMesa contexts, one per process (``get_context``, ``prepare_worker``).
* ``mesh``: the template split at part / UV seams (``split_seams``, ``RenderMesh``).
* ``iuv``: the IUV pass (``IUVRenderer``, ``RenderedFrame``).
* ``masks``: fine / coarse / UP-3D-style part masks from I, ``flip_iuv``.
* ``groundtruth``: joint visibility from depth and the consistency checks.
* ``shaded``: shaded previews (``render_shaded``).

Camera model and framing: ``mocagen.geometry.projection``; camera distributions:
``mocagen.sampling.camera``.
"""
