"""How each bake output is laid out in images, OpenEXR files and mesh attributes.

Pure Python and numpy (no ``bpy``): the names below are a contract with the artist and with
whatever reads the files, so they live in one place and are documented here.

Every output is split into *groups* of at most three values per shade point.  A group becomes one
Blender image (``<object>_<output>`` or ``<object>_<output>_<group>``; RGB = the values, A = 1 on
texels that hold a value, baked or margin, 0 elsewhere) or one mesh attribute
(``<prefix><output>`` or ``<prefix><output>_<group lower case>``, prefix ``sb_`` by default).  An
OpenEXR file ``<object>_<output>.exr`` holds all groups of one output plus ``A``:

- ``ao``: one group, grey.  Image RGB = ao; attribute ``sb_ao`` FLOAT_COLOR (RGB = ao, A = 1);
  EXR channel ``Y``.
- ``bent_normal``: one group, XYZ.  Image RGB = xyz; attribute ``sb_bent_normal`` FLOAT_VECTOR;
  EXR channels ``X Y Z``.
- ``irradiance``: one group, RGB.  Image ``<object>_irradiance``; attribute ``sb_irradiance``
  FLOAT_COLOR (A = 1); EXR channels ``R G B``.
- ``vector_irradiance``: three groups ``R G B``, each the XYZ vector of one colour channel.
  Images ``<object>_vector_irradiance_R`` (RGB = x, y, z of the red vector), ``_G``, ``_B``;
  attributes ``sb_vector_irradiance_r``, ``_g``, ``_b`` FLOAT_VECTOR (9 floats in all); EXR
  channels ``R.X R.Y R.Z G.X G.Y G.Z B.X B.Y B.Z``.
- ``sh1``: four groups ``L00 L1m1 L10 L11``, each the RGB of one coefficient.  Images
  ``<object>_sh1_L00`` ... ``_L11``; attributes ``sb_sh1_l00``, ``_l1m1``, ``_l10``, ``_l11``
  FLOAT_VECTOR (RGB in XYZ, 12 floats in all); EXR channels ``R.L00 R.L1m1 R.L10 R.L11 G.L00 ...
  B.L11`` (layer = colour channel, channel = coefficient).

Values are those of :mod:`addon.core`: AO in [0, 1]; irradiance E/pi (what Cycles' Diffuse
direct bake writes); vector irradiance v_c = integral of L_c V H omega (so E_c(n) = n . v_c);
band-1 real SH of L V H in Sloan's order (L1m1 is Y_1^-1 = -0.4886 y); bent normal a unit vector
(world space, or object or tangent space on request: ``bent_normal_space``).  With
``irradiance_space = "TANGENT"`` the vector irradiance's x, y, z and SH's band-1 directions are
along the orthonormal tangent frame (T', B', N') instead of world X, Y, Z (``addon/tangent_space.py``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SH_COEFFICIENTS = ("L00", "L1m1", "L10", "L11")
COLOURS = ("R", "G", "B")
AXES = ("X", "Y", "Z")


@dataclass(frozen=True)
class OutputLayout:
    """One output: its label, its groups of values and its OpenEXR channel names."""

    key: str                      # the core's output name
    label: str                    # what the UI calls it
    groups: tuple[str, ...]       # image/attribute suffixes; ("",) for a single group
    group_size: int               # values per group: 1 (AO) or 3
    exr_channels: tuple[str, ...]
    attribute_type: str           # FLOAT_COLOR or FLOAT_VECTOR
    colour_data: bool             # True if the values are colours (images get a colour space)

    @property
    def channel_count(self) -> int:
        return len(self.exr_channels)

    def image_name(self, base: str, group: str) -> str:
        return f"{base}_{self.key}" + (f"_{group}" if group else "")

    def attribute_name(self, prefix: str, group: str) -> str:
        return f"{prefix}{self.key}" + (f"_{group.lower()}" if group else "")

    def file_name(self, base: str) -> str:
        return f"{base}_{self.key}.exr"

    def split(self, values: np.ndarray) -> dict[str, np.ndarray]:
        """The core's array for this output (Q, ...) -> {group: (Q, group_size) float64}."""
        values = np.asarray(values, dtype=np.float64)
        q = len(values)
        if self.key == "ao":
            return {"": values.reshape(q, 1)}
        if self.key in ("bent_normal", "irradiance"):
            return {"": values.reshape(q, 3)}
        if self.key == "vector_irradiance":   # (Q, colour, xyz)
            return {colour: values[:, c, :] for c, colour in enumerate(COLOURS)}
        if self.key == "sh1":                 # (Q, colour, coefficient) -> per coefficient, RGB
            return {coefficient: values[:, :, k] for k, coefficient in enumerate(SH_COEFFICIENTS)}
        raise KeyError(self.key)

    def exr_values(self, values: np.ndarray) -> np.ndarray:
        """The core's array (Q, ...) -> (Q, channel_count) in the order of ``exr_channels``."""
        values = np.asarray(values, dtype=np.float64)
        return values.reshape(len(values), self.channel_count)  # (colour, component) row-major = the names' order


LAYOUTS = {
    "ao": OutputLayout("ao", "Ambient Occlusion", ("",), 1, ("Y",), "FLOAT_COLOR", False),
    "bent_normal": OutputLayout("bent_normal", "Bent Normal", ("",), 3, AXES, "FLOAT_VECTOR", False),
    "irradiance": OutputLayout("irradiance", "Irradiance", ("",), 3, COLOURS, "FLOAT_COLOR", True),
    "vector_irradiance": OutputLayout(
        "vector_irradiance", "Vector Irradiance", COLOURS, 3,
        tuple(f"{c}.{a}" for c in COLOURS for a in AXES), "FLOAT_VECTOR", False),
    "sh1": OutputLayout(
        "sh1", "Spherical Harmonics (L1)", SH_COEFFICIENTS, 3,
        tuple(f"{c}.{k}" for c in COLOURS for k in SH_COEFFICIENTS), "FLOAT_VECTOR", False),
}
ORDER = ("ao", "bent_normal", "irradiance", "vector_irradiance", "sh1")


def layout(key: str) -> OutputLayout:
    try:
        return LAYOUTS[key]
    except KeyError:
        raise ValueError(f"unknown output {key!r}; choose from {ORDER}") from None
