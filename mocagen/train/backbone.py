"""Image encoders: ResNet-50 / ResNet-18 (torchvision's when installed, else an equivalent
with torchvision-compatible parameter names, so its state dicts load) and a tiny CNN for
tests and CPU runs. Each maps (B, 3, H, W) -> (B, feature_dim). ``load_pretrained`` fills a
backbone from torchvision's cached ImageNet weights or a local state dict."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mocagen.errors import RecipeError, require

torch: Any = require("torch", "train", "the DenseRaC trainer")
nn: Any = torch.nn

BACKBONES = ("resnet50", "resnet18", "small", "tiny")


class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, inplanes: int, planes: int, stride: int = 1, downsample: Any = None) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(planes, planes, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample = downsample

    def forward(self, x: Any) -> Any:
        idt = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        return self.relu(self.bn2(self.conv2(out)) + idt)


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, inplanes: int, planes: int, stride: int = 1, downsample: Any = None) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = nn.Conv2d(planes, planes * 4, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(planes * 4)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample

    def forward(self, x: Any) -> Any:
        idt = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        return self.relu(self.bn3(self.conv3(out)) + idt)


class ResNet(nn.Module):
    """torchvision.models.ResNet without the classifier (``fc`` is Identity)."""

    def __init__(self, block: Any, layers: list[int]) -> None:
        super().__init__()
        self.inplanes = 64
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.layer1 = self._layer(block, 64, layers[0], 1)
        self.layer2 = self._layer(block, 128, layers[1], 2)
        self.layer3 = self._layer(block, 256, layers[2], 2)
        self.layer4 = self._layer(block, 512, layers[3], 2)
        self.avgpool = nn.AdaptiveAvgPool2d(1)
        self.fc = nn.Identity()
        self.feature_dim = 512 * block.expansion

    def _layer(self, block: Any, planes: int, blocks: int, stride: int) -> Any:
        down = None
        if stride != 1 or self.inplanes != planes * block.expansion:
            down = nn.Sequential(nn.Conv2d(self.inplanes, planes * block.expansion, 1, stride, bias=False),
                                 nn.BatchNorm2d(planes * block.expansion))  # fmt: skip
        mods = [block(self.inplanes, planes, stride, down)]
        self.inplanes = planes * block.expansion
        mods += [block(self.inplanes, planes) for _ in range(1, blocks)]
        return nn.Sequential(*mods)

    def forward(self, x: Any) -> Any:
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return torch.flatten(self.avgpool(x), 1)


class TinyCNN(nn.Module):
    """Four stride-2 conv blocks and a global average pool: a 128-D feature, fast on CPU."""

    def __init__(self, width: int = 32) -> None:
        super().__init__()
        chans = [3, width, width * 2, width * 4, width * 4]
        layers: list[Any] = []
        for a, b in zip(chans[:-1], chans[1:], strict=True):
            layers += [nn.Conv2d(a, b, 3, 2, 1, bias=False), nn.BatchNorm2d(b), nn.ReLU(inplace=True)]
        self.features = nn.Sequential(*layers)
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.feature_dim = chans[-1]

    def forward(self, x: Any) -> Any:
        return torch.flatten(self.pool(self.features(x)), 1)


class SmallCNN(nn.Module):
    """A CPU-sized encoder that keeps the body's layout: five stride-2 stages of two 3x3
    convolutions (32, 64, 128, 192, 256 channels), then the 4 x 4 map is flattened (not
    averaged) into a 512-D feature.

    Why not global average pooling: articulated pose is *where* the parts are. A shallow
    net whose pooled features are averaged over the image sees part histograms, which
    give the global orientation and little else (the tiny backbone learned only the root).
    The flattened map keeps a coarse position of every feature; with ``in_channels`` 29
    (parts one-hot + U, V, see :class:`mocagen.train.model.DenseRaC`) the first layers need
    not decode part numbers from one grey level.
    """

    def __init__(self, in_channels: int = 3, widths: tuple[int, ...] = (32, 64, 128, 192, 256), grid: int = 4,
                 feature_dim: int = 512) -> None:  # fmt: skip
        super().__init__()
        layers: list[Any] = []
        a = in_channels
        for b in widths:
            layers += [nn.Conv2d(a, b, 3, 2, 1, bias=False), nn.BatchNorm2d(b), nn.ReLU(inplace=True),
                       nn.Conv2d(b, b, 3, 1, 1, bias=False), nn.BatchNorm2d(b), nn.ReLU(inplace=True)]  # fmt: skip
            a = b
        self.features = nn.Sequential(*layers)
        self.pool = nn.AdaptiveAvgPool2d(grid)  # identity for 128 px inputs (128 / 2^5 = 4)
        self.fc = nn.Sequential(nn.Linear(a * grid * grid, feature_dim), nn.ReLU(inplace=True))
        self.feature_dim = feature_dim

    def forward(self, x: Any) -> Any:
        return self.fc(torch.flatten(self.pool(self.features(x)), 1))


def build_backbone(name: str, in_channels: int = 3) -> Any:
    """``resnet50`` | ``resnet18`` | ``small`` | ``tiny`` -> module with ``feature_dim``
    (randomly initialised). ``in_channels``: 3 (I/24, U, V) or 29 (see mocagen.train.model.encode_iuv)."""
    if name not in BACKBONES:
        raise ValueError(f"backbone: expected one of {BACKBONES}, found {name!r}")
    if name == "tiny":
        net = TinyCNN()
        if in_channels != 3:
            net.features[0] = nn.Conv2d(in_channels, net.features[0].out_channels, 3, 2, 1, bias=False)
        return net
    if name == "small":
        return SmallCNN(in_channels)
    net = _resnet(name)
    if in_channels != 3:
        net.conv1 = nn.Conv2d(in_channels, 64, 7, 2, 3, bias=False)
    return net


def _resnet(name: str) -> Any:
    try:
        import torchvision.models as tvm  # type: ignore[import-not-found]

        net = getattr(tvm, name)(weights=None)
        dim = net.fc.in_features
        net.fc = nn.Identity()
        net.feature_dim = dim
        return net
    except ImportError:
        return ResNet(Bottleneck, [3, 4, 6, 3]) if name == "resnet50" else ResNet(BasicBlock, [2, 2, 2, 2])


# torchvision's ImageNet weight files (IMAGENET1K_V2 first, then V1), as torch.hub caches them.
IMAGENET_FILES: dict[str, tuple[str, ...]] = {
    "resnet50": ("resnet50-11ad3fa6.pth", "resnet50-0676ba61.pth"),
    "resnet18": ("resnet18-f37072fd.pth",),
}


def imagenet_weights_path(name: str) -> Path:
    """The cached torchvision ImageNet weights of backbone ``name`` (never downloaded), or RecipeError."""
    if name not in IMAGENET_FILES:
        raise RecipeError(f"model.pretrained: imagenet: ImageNet weights exist for {sorted(IMAGENET_FILES)}, "
                          f"not model.backbone {name!r}; set model.pretrained to none or a local state dict")  # fmt: skip
    folder = Path(torch.hub.get_dir()) / "checkpoints"
    for fname in IMAGENET_FILES[name]:
        if (folder / fname).is_file():
            return folder / fname
    raise RecipeError(
        f"model.pretrained: imagenet: torchvision's {name} weights are not in {folder} (expected "
        f"{' or '.join(IMAGENET_FILES[name])}); mocagen never downloads them: copy the file there, or set "
        f"model.pretrained to a local state dict or none"
    )


def _backbone_state(state: Any) -> dict[str, Any]:
    """A bare state dict from a torchvision file, a {'state_dict': ...} wrapper or a mocagen checkpoint."""
    if isinstance(state, dict) and isinstance(state.get("state_dict"), dict):
        state = state["state_dict"]
    if isinstance(state, dict) and isinstance(state.get("model"), dict):  # a mocagen checkpoint: its backbone
        state = {k[len("backbone.") :]: v for k, v in state["model"].items() if k.startswith("backbone.")}
    if not isinstance(state, dict):
        return {}
    out = {}
    for k, v in state.items():
        k = str(k).removeprefix("module.")
        if not k.startswith("fc.") and hasattr(v, "shape"):  # the ImageNet classifier has no use here
            out[k] = v
    return out


def load_pretrained(backbone: Any, name: str, spec: str) -> Path | None:
    """Load ``model.pretrained`` (``none`` | ``imagenet`` | PATH) into ``backbone``; returns the file used.

    The file is read with ``torch.load(weights_only=True)`` (tensors only, no code runs) and
    must hold every parameter and buffer of the backbone with torchvision's names and shapes
    (``num_batches_tracked`` may be absent, as in torchvision's own files; ``fc.*`` is ignored).
    The first conv takes the 3 IUV channels, so an ImageNet ``conv1`` loads as is.
    """
    if spec == "none":
        return None
    path = imagenet_weights_path(name) if spec == "imagenet" else Path(spec).expanduser()
    if not path.is_file():
        raise RecipeError(f"model.pretrained: {spec!r}: no such file; expected none, imagenet or a state dict file")
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - pickle/zip errors of a damaged or foreign file
        raise RecipeError(f"{path}: model.pretrained: expected a torch state dict of tensors, found an unreadable "
                          f"file ({type(exc).__name__})") from exc  # fmt: skip
    state = _backbone_state(raw)
    own = backbone.state_dict()
    wanted = [k for k in own if not k.endswith("num_batches_tracked")]
    missing = [k for k in wanted if k not in state]
    unexpected = [k for k in state if k not in own]
    shaped = [k for k in own if k in state and tuple(state[k].shape) != tuple(own[k].shape)]
    if missing or unexpected or shaped:
        found = []
        if missing:
            found.append(f"{len(missing)} missing (e.g. {missing[0]!r})")
        if unexpected:
            found.append(f"{len(unexpected)} unexpected (e.g. {unexpected[0]!r})")
        if shaped:
            k = shaped[0]
            found.append(f"{len(shaped)} of another shape (e.g. {k!r}: file {tuple(state[k].shape)}, "
                         f"model {tuple(own[k].shape)})")  # fmt: skip
        raise RecipeError(f"{path}: model.pretrained: expected the {len(wanted)} tensors of a {name} backbone with "
                          f"torchvision's names, found {', '.join(found)}")  # fmt: skip
    backbone.load_state_dict(state, strict=False)
    return path
