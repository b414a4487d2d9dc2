"""Whether a bake fits in memory: what its shade points and images need against what is free."""
from __future__ import annotations

import os

from ..outputs import REGISTRY
from .errors import BakeError


def available_memory() -> int | None:
    """Bytes of memory available now (Linux: MemAvailable), or None where unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _bytes_per_point(settings) -> int:
    # Rasteriser and shade points (~300 B), the core's inputs and moments (~200 B), the results.
    values = sum(REGISTRY[o].channel_count(settings) for o in settings.outputs)
    return 500 + 16 * values


def check_memory(points: int, image_texels: int, settings, what: str) -> None:
    """Raises BakeError where ``points`` shade points and ``image_texels`` texels would not fit."""
    groups = sum(len(REGISTRY[o].groups(settings)) for o in settings.outputs)
    channels = sum(REGISTRY[o].channel_count(settings) + 1 for o in settings.outputs)
    needed = points * _bytes_per_point(settings) + image_texels * (16 * groups + 16 * channels + 8)
    available = available_memory()
    if available is not None and needed > 0.8 * available:
        raise BakeError(f"{what} is too large for memory: the bake needs about {needed / 2**30:.1f} GiB and "
                        f"{available / 2**30:.1f} GiB is available. Use a smaller image size or fewer outputs")
