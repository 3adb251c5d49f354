"""Platform selection: EGL and OSMesa each (in a fresh process, since PyOpenGL binds its
platform at first import), MOCAGEN_GL validation, and the all-failed error."""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys

import pytest

from mocagen.errors import RenderError
from mocagen.render import platforms
from mocagen.render.platforms.base import Platform, PlatformError

_PROBE = """
import json, numpy as np
from mocagen.render.platforms import get_context
from mocagen.render.iuv import IUVRenderer
ctx = get_context()
tri = dict(faces=np.array([[0, 2, 1]]), face_parts=np.array([7]), corner_uv=np.full((1, 3, 2), 0.5, np.float32))
V = np.array([[-1.0, -1, 2], [1, -1, 2], [0, 1, 2]])
K = np.array([[16.0, 0, 15.5], [0, 16, 15.5], [0, 0, 1]])
f = IUVRenderer(tri, 32, 32, cull=False).render(V, K, np.eye(3), np.zeros(3))
import hashlib, sys
sys.path.insert(0, {here!r})
from render_fakes import make_fake_body
from mocagen.geometry.projection import frame_camera, make_camera
b = make_fake_body()
fc = frame_camera(make_camera(30, 15, 3.0, 50), b.joints, b.vertices)
body = IUVRenderer(b, 128, 128).render_frame(b.vertices, fc)
digest = hashlib.sha256(body.iuv.tobytes() + body.depth.tobytes()).hexdigest()
print(json.dumps({**ctx.info(), "count": int((f.iuv[..., 0] == 7).sum()), "u": int(f.iuv[16, 16, 1]), "digest": digest}))
""".replace("{here!r}", repr(os.path.dirname(os.path.abspath(__file__))))


def _run(name: str, **env_extra: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MOCAGEN_GL": name, **env_extra}
    env.pop("PYOPENGL_PLATFORM", None)
    if "MOCAGEN_EGL_DEVICE" not in env_extra:
        env.pop("MOCAGEN_EGL_DEVICE", None)
    return subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=120)


@functools.cache
def _probe_run(name: str, device: str | None = None) -> subprocess.CompletedProcess:
    return _run(name, **({"MOCAGEN_EGL_DEVICE": device} if device is not None else {}))


def _probe(name: str, device: str | None = None) -> dict:
    proc = _probe_run(name, device)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["?"])[-1]
        if "no off-screen OpenGL" in last:
            pytest.skip(f"{name} unavailable here: {last}")
        raise AssertionError(proc.stderr)
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.gl
@pytest.mark.parametrize("name", ["egl", "osmesa"])
def test_platform_renders(name: str) -> None:
    info = _probe(name)
    assert info["platform"] == name
    assert info["version"].split()[0] >= "3.3"
    # the triangle spans 16 x 16 px around the centre: 128 px of area
    assert 120 <= info["count"] <= 136
    assert info["u"] in (127, 128)


@pytest.mark.gl
@pytest.mark.gl
def test_platforms_render_identical_pixels() -> None:
    digests = {name: _probe(name)["digest"] for name in ("egl", "osmesa")}
    assert digests["egl"] == digests["osmesa"]


@pytest.mark.gl
def test_egl_device_choice() -> None:
    info = _probe("egl", "0")
    if not info["detail"].startswith("device 0"):
        pytest.skip(f"EGL works here without device enumeration: {info['detail']}")
    proc = _run("egl", MOCAGEN_EGL_DEVICE="99")
    assert proc.returncode != 0
    assert "MOCAGEN_EGL_DEVICE='99': expected an index in 0.." in proc.stderr
    assert "install:" in proc.stderr


def test_prepare_worker_sets_llvmpipe_threads(monkeypatch) -> None:
    monkeypatch.setenv("LP_NUM_THREADS", "1")  # records the original, restored afterwards
    monkeypatch.delenv("LP_NUM_THREADS")
    cores = os.cpu_count() or 1
    platforms.prepare_worker(cores - 2)  # two spare cores: llvmpipe keeps its threads
    assert os.environ.get("LP_NUM_THREADS") is None or cores <= 2
    monkeypatch.delenv("LP_NUM_THREADS", raising=False)
    platforms.prepare_worker(cores - 1)  # one spare core: rasterize in the calling thread
    assert os.environ["LP_NUM_THREADS"] == "0"
    monkeypatch.setenv("LP_NUM_THREADS", "3")
    platforms.prepare_worker(64)
    assert os.environ["LP_NUM_THREADS"] == "3"  # an explicit setting wins


def test_mocagen_gl_validation(monkeypatch) -> None:
    monkeypatch.setenv("MOCAGEN_GL", "vulkan")
    with pytest.raises(RenderError, match="MOCAGEN_GL='vulkan'"):
        platforms.platform_names()
    monkeypatch.setenv("MOCAGEN_GL", "OSMesa")
    assert platforms.platform_names() == ["osmesa"]
    monkeypatch.setenv("MOCAGEN_GL", "auto")
    assert platforms.platform_names() == ["egl", "osmesa"]


class _Broken(Platform):
    pyopengl_platform = "broken"

    def create(self) -> None:  # skip the PyOpenGL binding check of the real create()
        self._create()

    def _create(self) -> None:
        raise PlatformError(f"cannot load lib{self.name}")

    def make_current(self) -> None: ...

    def _destroy(self) -> None: ...


def test_error_lists_every_platform(monkeypatch) -> None:
    import types

    mod = types.ModuleType("fake_platforms")
    for n in ("egl", "osmesa"):
        setattr(mod, n, type(n, (_Broken,), {"name": n, "packages": f"pkg-{n}"}))
    monkeypatch.setitem(sys.modules, "fake_platforms", mod)
    monkeypatch.setattr(platforms, "PLATFORMS", {"egl": ("fake_platforms", "egl"), "osmesa": ("fake_platforms", "osmesa")})
    with pytest.raises(RenderError) as err:
        platforms.create_platform(["egl", "osmesa"])
    msg = str(err.value)
    assert "egl: cannot load libegl [install: pkg-egl]" in msg
    assert "osmesa: cannot load libosmesa [install: pkg-osmesa]" in msg
