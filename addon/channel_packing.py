"""Channel packing: outputs (or one of their values) in chosen channels of one image or colour
attribute, as engines take AO in the red channel of an ORM texture (pure Python and numpy).

A packing is written ``R=ao,G=keep,B=0.5,A=1``: each channel of R, G, B, A takes

- an output with one value (``ao``), or one value of an output (``irradiance.G``,
  ``bent_normal.X``: its OpenEXR channel name, ``addon/outputs.py``);
- ``keep``: what the image (or attribute) packed into holds there; in a new one 0, alpha 1;
- a number in [0, 1]: that constant.

Channels not named are ``keep``.  A packed image is data: linear in every file format, no sRGB
curve (``addon/image_formats.py``).  Texels that hold no value (outside the islands and their
margin) keep what the existing image held, or the constants (``keep``: 0, alpha 1) in a new one.
Into an existing image its size is the bake's; a packing into a colour attribute writes the
attribute's domain and keeps its other channels.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CHANNELS = ("R", "G", "B", "A")
KEEP = "keep"
#: The name a packing's image, file and attribute take (``<object>_packed``, ``<object>.packed.<ext>``, ``sb_packed``).
PACKED = "packed"


@dataclass(frozen=True)
class PackSource:
    """What one channel takes: an output's value (``output``, ``component``), a constant, or keep."""

    kind: str               # "output", "constant" or "keep"
    output: str = ""
    component: int = 0      # index into the output's OpenEXR channels
    value: float = 0.0

    def text(self) -> str:
        if self.kind == "output":
            from .outputs import REGISTRY

            channels = REGISTRY[self.output].channels()
            return self.output if len(channels) == 1 else f"{self.output}.{channels[self.component]}"
        return KEEP if self.kind == "keep" else f"{self.value:g}"


def _source(channel: str, text: str) -> PackSource:
    from .outputs import REGISTRY

    text = text.strip()
    if text.lower() == KEEP:
        return PackSource("keep")
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is not None:
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"pack {channel}={text}: a constant must be in [0, 1]")
        return PackSource("constant", value=value)
    name, _, part = text.partition(".")
    key = name.lower().replace("-", "_")
    if key not in REGISTRY:
        raise ValueError(f"pack {channel}={text}: unknown output {name!r}; choose from {', '.join(REGISTRY)}, a "
                         "number in [0, 1] or keep")
    channels = REGISTRY[key].channels()
    if not part:
        if len(channels) != 1:
            raise ValueError(f"pack {channel}={text}: {key} has {len(channels)} values; name one "
                             f"({', '.join(f'{key}.{c}' for c in channels)})")
        return PackSource("output", key, 0)
    if part not in channels:
        raise ValueError(f"pack {channel}={text}: {key} has no value {part!r}; choose from {', '.join(channels)}")
    return PackSource("output", key, channels.index(part))


def parse(text: str) -> dict:
    """{channel: PackSource} of a packing (see the module docstring); {} for ""; ValueError naming
    what is wrong."""
    if not isinstance(text, str):
        raise ValueError(f"pack must be text such as 'R=ao,G=keep', got {text!r}")
    if not text.strip():
        return {}
    out = {}
    for item in text.split(","):
        channel, equals, source = item.partition("=")
        channel = channel.strip().upper()
        if not equals or channel not in CHANNELS:
            raise ValueError(f"pack {item.strip()!r}: write CHANNEL=SOURCE with CHANNEL one of R, G, B, A "
                             "(e.g. R=ao,G=keep,B=0)")
        if channel in out:
            raise ValueError(f"pack names channel {channel} twice")
        out[channel] = _source(channel, source)
    if not any(s.kind == "output" for s in out.values()):
        raise ValueError(f"pack {text!r} takes no output; name one, e.g. R=ao")
    return {c: out.get(c, PackSource("keep")) for c in CHANNELS}


def outputs_needed(packing: dict) -> tuple[str, ...]:
    """The outputs a packing reads."""
    return tuple(dict.fromkeys(s.output for s in packing.values() if s.kind == "output"))


def describe(packing: dict) -> str:
    return ",".join(f"{c}={packing[c].text()}" for c in CHANNELS)


def pack(packing: dict, values: dict, filled: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """The packed (..., 4) RGBA values: ``values`` {output: (..., C) its values, OpenEXR channel
    order}, ``filled`` (...) bool where they hold values, ``base`` (..., 4) what is packed into
    (None: a new one, 0 and alpha 1).  Where not ``filled``, the base stays."""
    shape = filled.shape
    out = np.zeros(shape + (4,), np.float32)
    out[..., 3] = 1.0
    if base is not None:
        out[...] = base
    for index, channel in enumerate(CHANNELS):
        source = packing[channel]
        if source.kind == "output":
            out[..., index] = np.where(filled, values[source.output][..., source.component], out[..., index])
        elif source.kind == "constant":
            out[..., index] = np.where(filled, source.value, out[..., index]) if base is not None else source.value
    return out


def file_channels(packing: dict) -> tuple[str, ...]:
    """The channels a packed file holds: R, G, B, and A only when the packing names it."""
    return CHANNELS if packing["A"].kind != "keep" else CHANNELS[:3]
