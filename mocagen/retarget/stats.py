"""How a set of motion sources covers pose space (``mocagen motions stats``).

Per source, from retarget-ed clips (the template's 58-joint ``theta`` at 30 fps): the
rotation angle of every body-23 joint (SMPL-24 minus the pelvis; local axis-angle norm,
degrees), a 2-D PCA embedding of body-23 rotations (flattened 3x3 matrices; PCA fitted on
all sources together), the pelvis height above the floor and horizontal root speed, and
clip lengths. ``draw_sheet`` (matplotlib, imported when called) puts them on one page.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mocagen.body.skeleton import JOINT_INDEX, JOINT_NAMES, SMPL24_INDEX
from mocagen.geometry.rotations import axis_angle_to_matrix
from mocagen.motion.clip import RetargetedClip

BODY23 = SMPL24_INDEX[1:]
BODY23_NAMES = tuple(JOINT_NAMES[j] for j in BODY23)
MAX_FRAMES_PER_SOURCE = 20_000  # frames kept for angles and the embedding (evenly spaced)


@dataclass
class SourceStats:
    """angles_deg: (F, 23) body-23 rotation angles; rotations: (F, 207) flattened matrices;
    pelvis_height_m, speed_mps: (F,); clip_seconds: (C,). F = sampled frames, C = clips."""

    name: str
    angles_deg: np.ndarray
    rotations: np.ndarray
    pelvis_height_m: np.ndarray
    speed_mps: np.ndarray
    clip_seconds: np.ndarray
    failures: list[tuple[str, str]] = field(default_factory=list)

    def summary(self) -> dict[str, object]:
        """Numbers of the text table: clips, frames, seconds, per-joint p5/p95 angles."""
        a = self.angles_deg
        return {
            "source": self.name, "clips": int(len(self.clip_seconds)), "failed": len(self.failures),
            "seconds_median": float(np.median(self.clip_seconds)) if len(self.clip_seconds) else 0.0,
            "seconds_total": float(self.clip_seconds.sum()), "frames_sampled": int(len(a)),
            "pelvis_height_m_p5_p95": _pct(self.pelvis_height_m), "speed_mps_p50_p95": _pct(self.speed_mps, (50, 95)),
            "angle_deg_p5_p95": {n: _pct(a[:, k]) for k, n in enumerate(BODY23_NAMES)},
        }  # fmt: skip


def _pct(x: np.ndarray, q: tuple[int, int] = (5, 95)) -> list[float]:
    return [round(float(v), 3) for v in np.percentile(x, q)] if len(x) else [0.0, 0.0]


def source_stats(name: str, clips: list[RetargetedClip], rest_joints: np.ndarray,
                 failures: list[tuple[str, str]] | None = None) -> SourceStats:  # fmt: skip
    """Stats of one source from its retargeted clips; rest_joints (58, 3) of the template."""
    angles, rots, heights, speeds, seconds = [], [], [], [], []
    pelvis_rest = float(rest_joints[JOINT_INDEX["pelvis"], 1])
    for clip in clips:
        theta = np.asarray(clip.theta, np.float64)
        trans = np.asarray(clip.root_translation, np.float64)
        seconds.append((len(theta) - 1) / clip.fps)
        angles.append(np.degrees(np.linalg.norm(theta[:, BODY23], axis=-1)))
        rots.append(axis_angle_to_matrix(theta[:, BODY23]).reshape(len(theta), -1))
        # the root only turns about Y, so the pelvis height is the root's plus its rest height
        heights.append(trans[:, 1] + pelvis_rest)
        step = np.linalg.norm(np.diff(trans[:, [0, 2]], axis=0), axis=-1) * clip.fps
        speeds.append(np.concatenate([step[:1], step]) if len(step) else np.zeros(len(theta)))
    if not clips:
        empty = np.zeros((0,))
        return SourceStats(name, np.zeros((0, 23)), np.zeros((0, 207)), empty, empty, empty, list(failures or []))
    a, r, h, v = (np.concatenate(x) for x in (angles, rots, heights, speeds))
    keep = np.unique(np.linspace(0, len(a) - 1, min(len(a), MAX_FRAMES_PER_SOURCE)).astype(np.int64))
    return SourceStats(name, a[keep], r[keep], h[keep], v[keep], np.array(seconds), list(failures or []))


def pca_embedding(sources: list[SourceStats]) -> tuple[list[np.ndarray], np.ndarray]:
    """2-D PCA of body-23 rotations over all sources: per source (F, 2), and the share of
    variance each of the 2 axes explains (2,)."""
    pooled = np.concatenate([s.rotations for s in sources if len(s.rotations)])
    mean = pooled.mean(axis=0)
    _, sv, vt = np.linalg.svd(pooled - mean, full_matrices=False)
    share = sv[:2] ** 2 / max(float((sv**2).sum()), 1e-12)
    return [(s.rotations - mean) @ vt[:2].T for s in sources], share


def draw_sheet(sources: list[SourceStats], out: str) -> None:
    """One PNG: 23 joint-angle histograms, the PCA embedding, pelvis heights, root speeds
    and clip lengths, one colour per source."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mocagen.files import atomic_path

    fig, axes = plt.subplots(6, 5, figsize=(20, 22))
    ax = axes.ravel()
    colours = [f"C{i}" for i in range(len(sources))]
    for k, joint in enumerate(BODY23_NAMES):
        for s, c in zip(sources, colours, strict=True):
            if len(s.angles_deg):
                ax[k].hist(s.angles_deg[:, k], bins=60, range=(0, 180), density=True, histtype="step", color=c)
        ax[k].set_title(f"{joint}: rotation angle (deg)", fontsize=9)
    emb, share = pca_embedding(sources)
    for e, s, c in zip(emb, sources, colours, strict=True):
        ax[23].scatter(e[:, 0], e[:, 1], s=1, alpha=0.3, color=c, label=s.name)
    ax[23].set_title(f"PCA of body-23 rotations ({100 * share[0]:.0f}% / {100 * share[1]:.0f}% of variance)", fontsize=9)
    panels = ((24, "pelvis_height_m", (0.0, 1.4), "pelvis height above the floor (m)"),
              (25, "speed_mps", (0.0, 5.0), "horizontal root speed (m/s)"),
              (26, "clip_seconds", (0.0, 60.0), "clip length (s)"))  # fmt: skip
    for idx, attr, rng, title in panels:
        for s, c in zip(sources, colours, strict=True):
            x = getattr(s, attr)
            if len(x):
                ax[idx].hist(np.clip(x, *rng), bins=60, range=rng, density=True, histtype="step", color=c)
        ax[idx].set_title(title, fontsize=9)
    handles = [plt.Line2D([], [], color=c, label=f"{s.name} ({len(s.clip_seconds)} clips)") for s, c in zip(sources, colours, strict=True)]
    ax[27].legend(handles=handles, loc="center", fontsize=12)
    for a in ax[27:]:
        a.axis("off")
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=60, format="png")
    plt.close(fig)
