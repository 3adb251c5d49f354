"""Shard bytes: independent of import order, call batching and time; damage detected
where data is read (fletcher32), named in one line; inspect on a missing or truncated
shard."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401 - decodes Zstd
import numpy as np
import pytest

from mocagen.errors import ShardError
from mocagen.shards.reader import open_dataset
from mocagen.shards.schema import Compression, fields_for_channels
from mocagen.shards.writer import ShardWriter, fletcher32, sha256_file

H, W = 32, 24
CHANNELS = ("iuv", "depth", "face_id")
SMALL = Compression(chunk_frames=4, gt_chunk_frames=8)
ROOT = Path(__file__).resolve().parents[2]


def fake_frames(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    out = {}
    for spec in fields_for_channels(CHANNELS):
        shape = (n, *spec.resolved_shape(H, W))
        if spec.dtype.startswith("float"):
            out[spec.name] = rng.normal(size=shape).astype(spec.dtype)
        else:
            out[spec.name] = rng.integers(0, 25, size=shape).astype(spec.dtype)
    out["iuv"][:, : H // 2] = 0  # background, so the chunks compress
    return out


def write(path: Path, clips: list[dict[str, np.ndarray]], batch: int | None = None,
          compression: Compression = SMALL) -> str:
    """Write ``clips``; ``batch`` frames per add_frames call (None: one call a clip)."""
    w = ShardWriter(path, H, W, CHANNELS, compression, attrs={"split": "train", "template_hash": "t", "recipe_hash": "r"})
    for i, c in enumerate(clips):
        w.begin_clip(i, 10 + i, f"seq/{i}", f"id{i}")
        n = len(c["iuv"])
        step = batch or n
        for a in range(0, n, step):
            w.add_frames({k: v[a : a + step] for k, v in c.items()})
        w.end_clip()
    return w.close().sha256


CLIPS = [fake_frames(n, s) for s, n in enumerate([5, 13, 1, 9])]


# -- the codec --------------------------------------------------------------------------


@pytest.mark.parametrize("length", [1, 2, 3, 720, 721, 65537, 200_001])
@pytest.mark.parametrize("fill", ["random", "zero", "ones"])
def test_fletcher32_is_hdf5s(tmp_path: Path, length: int, fill: str) -> None:
    """Our checksum is the 4 bytes HDF5's own fletcher32 filter appends (odd lengths too)."""
    rng = np.random.default_rng(length)
    data = {"random": rng.integers(0, 256, length, dtype=np.uint8), "zero": np.zeros(length, np.uint8),
            "ones": np.full(length, 255, np.uint8)}[fill]
    with h5py.File(tmp_path / "f.h5", "w") as f:
        ds = f.create_dataset("x", data=data, chunks=(length,), fletcher32=True)
        stored = ds.id.read_direct_chunk((0,))[1]
    assert stored[:-4] == data.tobytes()
    assert fletcher32(data.tobytes()).to_bytes(4, "little") == stored[-4:]


@pytest.mark.parametrize("codec", ["zstd", "gzip"])
def test_encoded_chunks_decode_through_hdf5(tmp_path: Path, codec: str) -> None:
    """Chunks we encode (shuffle + codec + fletcher32) read back exactly through HDF5's
    filters, edge chunk included, with a fletcher32 on every dataset."""
    comp = Compression(codec=codec, level=3, chunk_frames=4, gt_chunk_frames=8)
    path = tmp_path / "train-00000.h5"
    write(path, CLIPS, compression=comp)
    whole = {k: np.concatenate([c[k] for c in CLIPS]) for k in CLIPS[0]}
    with h5py.File(path, "r") as f:
        assert f.attrs["codec_library"].startswith("python-zstandard" if codec == "zstd" else "zlib")
        for spec in fields_for_channels(CHANNELS):
            ds = f[spec.name]
            assert ds.fletcher32, spec.name
            assert ds.shuffle == (not spec.is_image), spec.name
            np.testing.assert_array_equal(ds[()], whole[spec.name])
        assert all(f[f"clips/{k}"].fletcher32 for k in ("frame_start", "num_frames", "sequence_index"))


_GL_CHILD = textwrap.dedent("""
    import sys
    import numpy as np
    if sys.argv[1] == "gl":
        from mocagen.errors import RenderError
        from mocagen.render.platforms import get_context
        try:
            get_context()
        except RenderError as exc:
            print("NO-GL", exc)
            sys.exit(0)
    import h5py, hdf5plugin
    from mocagen.shards.schema import Compression
    from mocagen.shards.writer import ChunkEncoder
    rng = np.random.default_rng(0)
    chunk = np.zeros((16, 96, 96, 3), np.uint8)
    chunk[:, 20:80, 30:70] = rng.integers(0, 32, (16, 60, 40, 3), dtype=np.uint8)
    mine = ChunkEncoder(Compression(level=3)).encode(chunk, shuffle=False)
    with h5py.File(sys.argv[2], "w") as f:  # the same chunk through hdf5plugin's filter
        ds = f.create_dataset("x", data=chunk, chunks=chunk.shape, **hdf5plugin.Zstd(clevel=3))
        filt = ds.id.read_direct_chunk((0, 0, 0, 0))[1]
    maps = sorted({l.split()[-1] for l in open("/proc/self/maps") if "zstd" in l})
    print(mine.hex(), filt.hex(), ",".join(maps))
""")


def _child(mode: str, tmp_path: Path) -> tuple[str, str, str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    proc = subprocess.run([sys.executable, "-c", _GL_CHILD, mode, str(tmp_path / f"{mode}.h5")],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout.strip().splitlines()[-1]
    if out.startswith("NO-GL"):
        pytest.skip(f"no off-screen GL: {out}")
    mine, filt, maps = out.split(" ")
    return mine, filt, maps


def test_chunk_bytes_do_not_depend_on_gl_loaded_first(tmp_path: Path) -> None:
    """The same chunk in a process that created a GL context (Mesa maps the system
    libzstd) before importing hdf5plugin, and in one that did not: our encoder gives the
    same bytes in both. (hdf5plugin's filter itself need not: it binds to whichever
    libzstd is in the global scope first; that is shown, not asserted, by the maps.)"""
    plain, gl = _child("plain", tmp_path), _child("gl", tmp_path)
    assert plain[0] == gl[0]
    assert len(plain[0]) > 100
    print("filter equal across processes:", plain[1] == gl[1], "| zstd maps with GL:", gl[2])


# -- the file ---------------------------------------------------------------------------


def test_bytes_do_not_depend_on_batching_or_time(tmp_path: Path) -> None:
    """Frames delivered one at a time, 3 at a time or a clip at a time, a second apart:
    one sha256."""
    a = write(tmp_path / "a" / "train-00000.h5", CLIPS)
    time.sleep(1.1)
    b = write(tmp_path / "b" / "train-00000.h5", CLIPS, batch=1)
    c = write(tmp_path / "c" / "train-00000.h5", CLIPS, batch=3)
    assert a == b == c


def test_empty_shard_reads(tmp_path: Path) -> None:
    """A shard whose every clip was skipped: no frames, empty checksummed clip table."""
    path = tmp_path / "train-00000.h5"
    write(path, [])
    with h5py.File(path, "r") as f:
        assert f["iuv"].shape == (0, H, W, 3) and f["clips/frame_start"].shape == (0,)
        assert f["clips/frame_start"].fletcher32


def _dataset(tmp_path: Path) -> Path:
    """A dataset dir of one shard with a manifest (as a build lays it out)."""
    root = tmp_path / "ds"
    path = root / "shards" / "train-00000.h5"
    digest = write(path, CLIPS)
    manifest = {"format": "mocagen-dataset", "schema_version": 1,
                "shards": [{"name": path.name, "split": "train", "sha256": digest, "bytes": path.stat().st_size}]}
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root


def _flip_mid_chunk(path: Path, dataset: str, index: int) -> None:
    with h5py.File(path, "r") as f:
        info = f[dataset].id.get_chunk_info(index)
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset + info.size // 2)
        b = fh.read(1)
        fh.seek(info.byte_offset + info.size // 2)
        fh.write(bytes([b[0] ^ 0x5A]))


@pytest.mark.parametrize(("dataset", "chunk", "row"), [("iuv", 2, 9), ("pose", 1, 12), ("depth", 0, 0)])
def test_flipped_byte_is_detected_by_the_reader(tmp_path: Path, dataset: str, chunk: int, row: int) -> None:
    root = _dataset(tmp_path)
    path = root / "shards" / "train-00000.h5"
    ds = open_dataset(root)
    whole = np.concatenate([c[dataset] for c in CLIPS])
    np.testing.assert_array_equal(ds["train"].read(row)[dataset], whole[row])
    ds.close()
    _flip_mid_chunk(path, dataset, chunk)
    split = open_dataset(root)["train"]  # the header is intact: opens
    with pytest.raises(ShardError) as err:
        split.read(row)
    msg = str(err.value)
    assert str(path) in msg and f"dataset {dataset!r}" in msg and "\n" not in msg
    assert "fletcher32" in msg and "mocagen build" in msg
    clip = next(c for c in split.clips() if c.start <= row < c.start + c.num_frames)
    with pytest.raises(ShardError, match=dataset):
        split.read_clip(clip, [dataset])
    other = "iuv" if dataset != "iuv" else "pose"
    assert split.read(row, [other])[other].shape  # the intact datasets still read
    with pytest.raises(ShardError, match="sha256"):
        open_dataset(root, verify=True)


def test_verify_passes_an_intact_dataset(tmp_path: Path) -> None:
    root = _dataset(tmp_path)
    split = open_dataset(root, verify=True)["train"]
    np.testing.assert_array_equal(split.read(18)["pose"], CLIPS[2]["pose"][0])


def test_damaged_clip_table_is_named(tmp_path: Path) -> None:
    root = _dataset(tmp_path)
    path = root / "shards" / "train-00000.h5"
    _flip_mid_chunk(path, "clips/frame_start", 0)
    with pytest.raises(ShardError) as err:
        open_dataset(root)
    assert str(path) in str(err.value) and "clips/frame_start" in str(err.value)


# -- mocagen inspect -----------------------------------------------------------------------


def _inspect(root: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    return subprocess.run([sys.executable, "-m", "mocagen", "inspect", str(root)], capture_output=True, text=True,
                          env=env, timeout=120)


def _inspectable(tmp_path: Path) -> Path:
    """A dataset dir with the manifest inspect reads (from a tiny real ShardWriter file)."""
    root = _dataset(tmp_path)
    path = root / "shards" / "train-00000.h5"
    m = {"format": "mocagen-dataset", "schema_version": 1, "mocagen_version": "x", "recipe_hash": "r" * 64,
         "template_hash": "t" * 64, "resolution": [W, H], "channels": list(CHANNELS),
         "compression": {"codec": "zstd", "level": 3, "chunk_frames": 4}, "frames": 28, "bytes": path.stat().st_size,
         "splits": {"train": {"frames": 28, "clips": 4, "sequences": [0, 1, 2, 3], "identities": [10, 11, 12, 13],
                              "shards": 1, "bytes": path.stat().st_size}},
         "skipped": [], "shards": [{"name": path.name, "split": "train", "sha256": sha256_file(path),
                                    "bytes": path.stat().st_size, "num_frames": 28}]}
    (root / "manifest.json").write_text(json.dumps(m))
    return root


def test_inspect_reads_an_intact_dataset(tmp_path: Path) -> None:
    root = _inspectable(tmp_path)
    proc = _inspect(root)
    assert proc.returncode == 0, proc.stderr
    assert "train" in proc.stdout and "28" in proc.stdout


@pytest.mark.parametrize("damage", ["missing", "truncated"])
def test_inspect_names_a_missing_or_truncated_shard(tmp_path: Path, damage: str) -> None:
    root = _inspectable(tmp_path)
    path = root / "shards" / "train-00000.h5"
    if damage == "missing":
        path.unlink()
    else:
        path.write_bytes(path.read_bytes()[:1000])
    proc = _inspect(root)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith(f"error: {path}:")
    assert ("found no file" if damage == "missing" else "found 1000 bytes") in lines[0]
    assert "mocagen build" in lines[0]
