"""Mixed precision and memory layout of the trainer's network (keys ``optim.amp``,
``model.channels_last``, ``data.pin_memory``).

Only the network (backbone + regressor) runs under ``torch.autocast``; its outputs are cast
back to float32 before the body model, the soft renderer and the losses, which stay in
float32: bf16 keeps 8 bits of mantissa, about 4 mm at 1 m, too coarse for the soft
z-buffer's 2 cm depth scale. fp16 adds a ``GradScaler`` on the generator's loss; the
discriminators (small MLPs) stay float32. ``auto`` means bf16 on a CUDA device that
supports it, else fp16, and off on CPU.
"""

from __future__ import annotations

import contextlib
from typing import Any

from mocagen.errors import require

torch: Any = require("torch", "train", "the DenseRaC trainer")

AMP_MODES = ("auto", "off", "bf16", "fp16")


def resolve_amp(mode: str, device: Any) -> str:
    """``optim.amp`` on ``device`` -> ``off`` | ``bf16`` | ``fp16``."""
    if mode not in AMP_MODES:
        raise ValueError(f"optim.amp: expected one of {AMP_MODES}, found {mode!r}")
    if mode != "auto":
        return mode
    if torch.device(device).type != "cuda":
        return "off"
    return "bf16" if torch.cuda.is_bf16_supported() else "fp16"


def resolve_flag(value: str | bool, device: Any) -> bool:
    """``auto`` -> on CUDA only; a bool is taken as is."""
    return torch.device(device).type == "cuda" if value == "auto" else bool(value)


class Precision:
    """How the network's forward and the generator's backward run.

    ``forward(model, image)`` -> the model's dict of float32 tensors;
    ``step(loss, optimizer)`` -> backward (scaled for fp16) and the optimizer step.
    """

    def __init__(self, amp: str = "off", device: Any = "cpu", channels_last: bool = False,
                 init_scale: float = 2.0**16) -> None:  # fmt: skip
        self.device_type = torch.device(device).type
        self.amp = resolve_amp(amp, device)
        self.dtype = {"off": None, "bf16": torch.bfloat16, "fp16": torch.float16}[self.amp]
        self.channels_last = channels_last
        self.scaler = torch.amp.GradScaler(self.device_type, init_scale=init_scale) if self.amp == "fp16" else None

    def autocast(self) -> Any:
        if self.dtype is None:
            return contextlib.nullcontext()
        return torch.autocast(self.device_type, dtype=self.dtype)

    def prepare(self, model: Any) -> Any:
        """The model in this layout (channels-last moves every 4-D weight to NHWC)."""
        return model.to(memory_format=torch.channels_last) if self.channels_last else model

    def forward(self, model: Any, image: Any) -> dict[str, Any]:
        if self.channels_last:
            image = image.contiguous(memory_format=torch.channels_last)
        with self.autocast():
            out = model(image)
        return {k: v.float() for k, v in out.items()}

    def step(self, loss: Any, optimizer: Any) -> None:
        if self.scaler is None:
            loss.backward()
            optimizer.step()
            return
        self.scaler.scale(loss).backward()
        self.scaler.step(optimizer)  # skipped when a gradient is inf/nan; the scale then shrinks
        self.scaler.update()

    def describe(self) -> dict[str, Any]:
        return {"amp": self.amp, "channels_last": self.channels_last,
                "grad_scaler": self.scaler is not None}  # fmt: skip


def precision_for(cfg: Any, device: Any) -> Precision:
    """The Precision of a TrainConfig on ``device``."""
    return Precision(cfg.optim.amp, device, resolve_flag(cfg.model.channels_last, device))
