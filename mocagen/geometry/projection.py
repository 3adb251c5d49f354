"""Camera model and projection (pure math): world -> camera -> pixels, crops, weak perspective.

Conventions (also in docs/render.md, "Conventions"):

* World frame: metres, Y up, the body faces +Z (mocagen.body.skeleton).
* Camera frame: OpenCV, x right, y down, z forward (z > 0 in front of the camera).
  ``X_cam = R @ X_world + t``; R (3, 3) and t (3,) are world-to-camera.
* Pixels: OpenCV, the centre of pixel (row i, column j) is at (u, v) = (j, i); an image
  of width W spans u in [-0.5, W - 0.5]. Perspective: ``u = fx x / z + cx``;
  orthographic: ``u = fx x + cx`` (fx in pixels per metre).
* Weak perspective (HMR / SPIN / DenseRaC): ``x_n = s * X[:2] + [tx, ty]`` where
  ``X = R @ (J_world - root_world)`` (camera-aligned, root-centred, y down) and
  ``x_n = 2 * u / out_size - 1`` (SPIN's keypoint normalisation).

``make_camera`` builds a sequence camera (K, R, t) from explicit parameters (the random
draw of those parameters is ``mocagen.sampling.camera.sample_camera``). Per frame:
``frame_camera(camera, joints, vertices) -> FrameCamera`` frames the person's projected
box so that its longer side is ``camera.person_px`` pixels in an ``out_size`` square crop
and fits the weak-perspective camera to the projected joints; ``frame_cameras`` does T
frames of a clip at once (vectorized: what the builder uses). ``person_boxes`` is that crop
rule alone, for person bounds measured in an image (``mocagen predict`` crops DensePose
output with it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocagen.errors import RenderError

PROJECTIONS = ("perspective", "orthographic")
MIN_DEPTH_M = 0.05  # near clip of the renderer; a body closer than this cannot be framed


@dataclass(frozen=True)
class Camera:
    """The camera of one sequence (full frame).

    Attributes:
        R: (3, 3) float64 world-to-camera rotation (rows: camera x, y, z axes in world).
        t: (3,) float64 world-to-camera translation; camera centre = -R.T @ t.
        K: (3, 3) float64 full-frame intrinsics (orthographic: fx, fy in px per metre).
        image_size: (width, height) of the full frame.
        projection: "perspective" or "orthographic".
        person_px: longer side of the person's box in the crop, pixels.
        out_size: side of the square crop, pixels.
        azimuth_deg, elevation_deg, distance_m, fov_deg, roll_deg: the parameters it was made from.
    """

    R: np.ndarray
    t: np.ndarray
    K: np.ndarray
    image_size: tuple[int, int]
    projection: str
    person_px: float
    out_size: int
    azimuth_deg: float = 0.0
    elevation_deg: float = 0.0
    distance_m: float = 0.0
    fov_deg: float = 0.0
    roll_deg: float = 0.0

    @property
    def center(self) -> np.ndarray:
        """(3,) camera centre in world coordinates."""
        return -self.R.T @ self.t


@dataclass(frozen=True)
class FrameCamera:
    """The camera of one rendered frame: the sequence camera cropped around the person.

    Attributes:
        K: (3, 3) float64 intrinsics of the ``out_size`` crop (what the renderer uses).
        R, t: (3, 3), (3,) float64 world-to-camera, as the sequence camera.
        box: (4,) float64 crop box [x0, y0, x1, y1] in full-frame pixel coordinates
            (edges: the crop covers u in [x0, x1]); always square.
        out_size: crop side in pixels.
        projection: "perspective" or "orthographic".
        weak_perspective: (3,) float64 (s, tx, ty), see the module docstring.
        wp_residual_px: RMS distance in crop pixels between the weak-perspective and the
            true projection of the joints.
        joints2d: (J, 2) float64 projected joints in crop pixels.
        joints_depth: (J,) float64 camera z of the joints, metres.
        min_depth_m: smallest camera z of the vertices.
    """

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    box: np.ndarray
    out_size: int
    projection: str
    weak_perspective: np.ndarray
    wp_residual_px: float
    joints2d: np.ndarray
    joints_depth: np.ndarray
    min_depth_m: float

    def to_record(self) -> dict[str, np.ndarray]:
        """The per-frame camera fields as float32 arrays for a shard: K (3, 3), R (3, 3),
        t (3,), box (4,), weak_perspective (3,), wp_residual_px ()."""
        return {
            "K": self.K.astype(np.float32), "R": self.R.astype(np.float32), "t": self.t.astype(np.float32),
            "box": self.box.astype(np.float32), "weak_perspective": self.weak_perspective.astype(np.float32),
            "wp_residual_px": np.array(self.wp_residual_px, np.float32),
        }  # fmt: skip


def look_at_rotation(eye: np.ndarray, target: np.ndarray, roll_deg: float = 0.0) -> np.ndarray:
    """(3, 3) world-to-camera rotation of an OpenCV camera at ``eye`` looking at ``target``,
    world +Y up in the image (before roll)."""
    forward = np.asarray(target, np.float64) - np.asarray(eye, np.float64)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    R = np.stack([right, down, forward])
    if roll_deg:
        c, s = np.cos(np.radians(roll_deg)), np.sin(np.radians(roll_deg))
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R
    return R


def make_camera(
    azimuth_deg: float,
    elevation_deg: float,
    distance_m: float,
    fov_deg: float,
    look_at: np.ndarray | None = None,
    roll_deg: float = 0.0,
    person_px: float = 165.0,
    image_size: tuple[int, int] = (1920, 1080),
    out_size: int = 224,
    projection: str = "perspective",
) -> Camera:
    """A camera from explicit parameters (their meaning: mocagen.sampling.camera.CameraSpec).

    ``look_at`` (3,) world point the optical axis passes through; default (0, 1, 0).
    """
    target = np.array([0.0, 1.0, 0.0]) if look_at is None else np.asarray(look_at, np.float64)
    az, el = np.radians(azimuth_deg), np.radians(np.clip(elevation_deg, -85.0, 85.0))
    eye = target + distance_m * np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
    R = look_at_rotation(eye, target, roll_deg)
    width, height = image_size
    f = 0.5 * height / np.tan(np.radians(fov_deg) / 2)
    if projection == "orthographic":
        f = f / distance_m  # px per metre equal to the perspective scale at the look-at point
    K = np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])
    return Camera(
        R=R, t=-R @ eye, K=K, image_size=(int(width), int(height)), projection=projection,
        person_px=float(person_px), out_size=int(out_size), azimuth_deg=float(azimuth_deg),
        elevation_deg=float(elevation_deg), distance_m=float(distance_m), fov_deg=float(fov_deg),
        roll_deg=float(roll_deg),
    )  # fmt: skip


def to_camera_frame(points: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N, 3) world points -> (N, 3) float64 camera coordinates."""
    return np.asarray(points, np.float64) @ np.asarray(R, np.float64).T + np.asarray(t, np.float64)


def project(
    points: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray, projection: str = "perspective"
) -> tuple[np.ndarray, np.ndarray]:
    """Project world points.

    Args:
        points: (N, 3) world coordinates, metres.
        K: (3, 3) intrinsics; R (3, 3), t (3,) world-to-camera.
    Returns:
        uv: (N, 2) float64 pixel coordinates (pixel centres at integers).
        z: (N,) float64 camera depth, metres.
    """
    cam = to_camera_frame(points, R, t)
    z = cam[:, 2]
    if projection == "orthographic":
        xy = cam[:, :2]
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = cam[:, :2] / z[:, None]
    uv = xy * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]])
    uv[:, 0] += K[0, 1] * xy[:, 1]
    return uv, z


def crop_intrinsics(K: np.ndarray, box: np.ndarray, out_size: int) -> np.ndarray:
    """(3, 3) intrinsics of the square crop ``box`` = [x0, y0, x1, y1] resized to ``out_size``
    ((T, 3, 3) for (T, 4) boxes).

    Pixel edges map to edges: full-frame u = x0 is crop u' = -0.5, so
    ``u' = s (u - x0) - 0.5`` with ``s = out_size / (x1 - x0)``.
    """
    box = np.asarray(box, np.float64)
    b = box.reshape(-1, 4)
    s = out_size / (b[:, 2] - b[:, 0])
    A = np.zeros((len(b), 3, 3))
    A[:, 0, 0] = A[:, 1, 1] = s
    A[:, 0, 2], A[:, 1, 2], A[:, 2, 2] = -s * b[:, 0] - 0.5, -s * b[:, 1] - 0.5, 1.0
    out = A @ np.asarray(K, np.float64)
    return out[0] if box.ndim == 1 else out


def person_boxes(lo: np.ndarray, hi: np.ndarray, out_size: int, person_px: float) -> np.ndarray:
    """The builder's crop: square boxes around person bounds whose longer side becomes
    ``person_px`` of the ``out_size`` crop side.

    Args:
        lo, hi: (T, 2) min and max full-frame pixel coordinates of each person (edges).
    Returns:
        (T, 4) float64 boxes [x0, y0, x1, y1], centred on the bounds, side ``extent * out_size / person_px``.
    Raises:
        RenderError when a person has no positive extent.
    """
    lo, hi = np.asarray(lo, np.float64).reshape(-1, 2), np.asarray(hi, np.float64).reshape(-1, 2)
    extent = (hi - lo).max(axis=1)
    if not (extent > 0).all():
        raise RenderError(f"person box: expected a body of positive size on screen, found extent {extent.min()} px")
    half, centre = (extent * out_size / person_px / 2)[:, None], (lo + hi) / 2
    return np.concatenate([centre - half, centre + half], axis=1)


def crop_affine(box: np.ndarray, out_size: int) -> np.ndarray:
    """(2, 3) float64 affine map of full-frame pixels to the crop of ``box`` (crop_intrinsics' map):
    ``u' = s (u - x0) - 0.5``, ``s = out_size / (x1 - x0)`` (``cv2.warpAffine`` takes it as is)."""
    return crop_intrinsics(np.eye(3), np.asarray(box, np.float64), out_size)[:2]


def fit_weak_perspective(X: np.ndarray, x_n: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares (s, tx, ty) with ``x_n ~ s * X[:, :2] + [tx, ty]``.

    Args:
        X: (N, 3) camera-aligned root-centred joints; x_n: (N, 2) normalised crop coordinates.
    Returns:
        (3,) float64 (s, tx, ty) and the RMS residual in normalised units.
    """
    sol, rms = fit_weak_perspectives(np.asarray(X)[None], np.asarray(x_n)[None])
    return sol[0], float(rms[0])


def fit_weak_perspectives(X: np.ndarray, x_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """fit_weak_perspective of T frames at once: X (T, N, 3), x_n (T, N, 2) -> (T, 3), (T,).

    Closed form of the 3-unknown linear least squares: s is the regression slope of the
    centred points, (tx, ty) the mean offset.
    """
    P, q = np.asarray(X, np.float64)[..., :2], np.asarray(x_n, np.float64)
    Pm, qm = P.mean(axis=1, keepdims=True), q.mean(axis=1, keepdims=True)
    var = ((P - Pm) ** 2).sum(axis=(1, 2))
    s = np.divide(((P - Pm) * (q - qm)).sum(axis=(1, 2)), var, out=np.zeros_like(var), where=var > 0)
    t = qm[:, 0] - s[:, None] * Pm[:, 0]
    res = s[:, None, None] * P + t[:, None] - q
    rms = np.sqrt((res**2).sum(axis=2).mean(axis=1))
    return np.concatenate([s[:, None], t], axis=1), rms


def projected_bounds(vertices: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full-frame pixel bounds of posed bodies under the sequence camera.

    Args:
        vertices: (T, V, 3) world vertices of T frames (or (V, 3) for one).
    Returns:
        lo, hi: (T, 2) float64 min and max pixel coordinates; zmin: (T,) float64 nearest depth.

    OpenCV's affine transform in float32 over all T x V points, then per-frame extremes
    of x / z and y / z (u is monotonic in x / z when K has no skew): ~2x faster than
    per-frame numpy (0.07 vs 0.16 ms a frame for 14k vertices); the box only needs the
    extremes.
    """
    import cv2

    v = np.asarray(vertices, np.float32)
    v = v[None] if v.ndim == 2 else v
    T, V = v.shape[:2]
    M = np.concatenate([camera.R, camera.t[:, None]], axis=1).astype(np.float32)
    cam = cv2.transform(np.ascontiguousarray(v).reshape(-1, 1, 3), M).reshape(T, V, 3)
    z = cam[..., 2]
    zmin = z.min(axis=1).astype(np.float64)
    K = camera.K
    if camera.projection == "orthographic" or K[0, 1] != 0 or not zmin.min() > 0:
        uv = [project(f, K, camera.R, camera.t, camera.projection)[0] for f in v]
        return np.array([p.min(axis=0) for p in uv]), np.array([p.max(axis=0) for p in uv]), zmin
    inv = np.float32(1.0) / z
    x, y = cam[..., 0] * inv, cam[..., 1] * inv
    f, c = np.array([K[0, 0], K[1, 1]]), np.array([K[0, 2], K[1, 2]])
    lo = np.stack([x.min(axis=1), y.min(axis=1)], axis=1).astype(np.float64) * f + c
    hi = np.stack([x.max(axis=1), y.max(axis=1)], axis=1).astype(np.float64) * f + c
    return lo, hi, zmin


def project_frames(
    points: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray, projection: str = "perspective"
) -> tuple[np.ndarray, np.ndarray]:
    """Project T frames of world points, each frame with its own intrinsics.

    Args:
        points: (T, N, 3) world coordinates; K: (T, 3, 3) (e.g. the crops' intrinsics);
        R (3, 3), t (3,): world-to-camera, shared by the frames.
    Returns:
        uv: (T, N, 2) float64 pixel coordinates; cam: (T, N, 3) float64 camera coordinates.
    """
    cam = np.asarray(points, np.float64) @ np.asarray(R, np.float64).T + np.asarray(t, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = cam[..., :2] if projection == "orthographic" else cam[..., :2] / cam[..., 2:3]
    return np.einsum("tab,tnb->tna", K[:, :2, :2], xy) + K[:, None, :2, 2], cam


def frame_cameras(
    camera: Camera,
    joints3d: np.ndarray,
    vertices: np.ndarray,
    out_size: int | None = None,
    person_px: float | None = None,
    root_index: int = 1,
) -> list[FrameCamera]:
    """Frame T posed bodies at once: tracking crop, crop intrinsics, weak-perspective fit.

    Args:
        camera: the sequence camera (make_camera, or mocagen.sampling.camera.sample_camera).
        joints3d: (T, J, 3) world joints (e.g. PosedBody.joints).
        vertices: (T, V, 3) world vertices (their projected box is the person box).
        out_size, person_px: override the camera's values.
        root_index: joint the weak-perspective 3D joints are centred on (1 = pelvis).
    Raises:
        RenderError when part of a body is closer than MIN_DEPTH_M or behind the camera.
    """
    out = int(out_size or camera.out_size)
    px = float(person_px or camera.person_px)
    J = np.asarray(joints3d, np.float64)
    # 1. Person box in the full frame from the projected vertices: a square around their
    #    bounding box whose longer side becomes px of the out pixels.
    lo, hi, zmin = projected_bounds(vertices, camera)
    if camera.projection == "perspective" and not zmin.min() > MIN_DEPTH_M:
        k = int(np.argmin(zmin))
        raise RenderError(f"frame_camera: frame {k}: body reaches {zmin[k]:.3f} m from the camera; expected > {MIN_DEPTH_M} m")
    box = person_boxes(lo, hi, out, px)
    K = crop_intrinsics(camera.K, box, out)
    # 2. Joints in the crop, and the weak-perspective camera fitted to them.
    j2d, cam = project_frames(J, K, camera.R, camera.t, camera.projection)
    jz = cam[..., 2]
    X = (J - J[:, root_index : root_index + 1]) @ camera.R.T
    wp, res_n = fit_weak_perspectives(X, 2.0 * j2d / out - 1.0)
    return [
        FrameCamera(K=K[k], R=camera.R, t=camera.t, box=box[k], out_size=out, projection=camera.projection,
                    weak_perspective=wp[k], wp_residual_px=float(res_n[k]) * out / 2.0, joints2d=j2d[k],
                    joints_depth=jz[k], min_depth_m=float(zmin[k]))
        for k in range(len(J))
    ]  # fmt: skip


def frame_camera(
    camera: Camera,
    joints3d: np.ndarray,
    vertices: np.ndarray,
    out_size: int | None = None,
    person_px: float | None = None,
    root_index: int = 1,
) -> FrameCamera:
    """Frame one posed body (frame_cameras of one frame): joints3d (J, 3), vertices (V, 3)."""
    return frame_cameras(camera, np.asarray(joints3d)[None], np.asarray(vertices)[None], out_size, person_px, root_index)[0]


def weak_perspective_project(wp: np.ndarray, X: np.ndarray, out_size: int) -> np.ndarray:
    """(N, 3) camera-aligned root-centred points -> (N, 2) crop pixels under (s, tx, ty)."""
    x_n = wp[0] * np.asarray(X, np.float64)[:, :2] + wp[1:3]
    return (x_n + 1.0) * out_size / 2.0
