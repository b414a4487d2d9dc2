"""The output registry: every bake output, stated once (pure Python and numpy, no ``bpy``).

Each :class:`Output` says what the output is and how every part of the add-on treats it: its key
(the core's name, the CLI's ``--outputs`` name, the ``use_<key>`` switch of the panel), label and
help text; how its values are laid out (:class:`Axis`: colour channels, vector components, SH
coefficients), which the image, attribute and OpenEXR names follow; its value range; the core's
moments it is derived from (:class:`Moments`), whether the AO distance bounds it and whether it
takes the world's and the lamps' light; its colour space and the encoding of its integer images;
how it turns into object or tangent space; and how it previews.  The core binding, the plan, the
settings, the panel and its properties, the command line, the farm's job templates, the previews
and the write-back all read :data:`REGISTRY`, so an output is added in one place: one entry (and,
when it needs moments the core does not compute yet, the core's part).

How values are laid out (names are a contract with artists and with whatever reads the files).
An output's values at a shade point have the shape of its axes (outermost first); they are split
into *groups* along its ``group_axis`` (or one group), each of at most three values:

- a group becomes one Blender image ``<object>_<output>`` or ``<object>_<output>_<group>`` (RGB =
  the values, a single value repeated as grey; A = 1 on texels that hold a value, baked or
  margin, 0 elsewhere) or one mesh attribute ``<prefix><output>`` or ``<prefix><output>_<group
  lower case>`` (prefix ``sb_`` by default);
- one OpenEXR file (named by ``addon/output_files.py``: ``<object>.<output>.exr``) holds every
  value of the output as channels named by their labels joined with ``.``, outermost first
  (``Y`` for a single value), plus ``A``.

The outputs (values as :mod:`addon.core` returns them):

- ``ao``: one value in [0, 1].  Image RGB = ao; attribute ``sb_ao`` FLOAT_COLOR (RGB = ao,
  A = 1); EXR channel ``Y``.
- ``bent_normal``: a unit vector, axis ``X Y Z``.  Attribute FLOAT_VECTOR; EXR ``X Y Z``.
  World space, or object or tangent space (``bent_normal_space``); its images and files signed,
  or as a normal map, 0.5 + 0.5 v with OpenGL's or DirectX's green (``bent_normal_encoding``;
  integer images and files always as a normal map, OpenGL's unless DirectX is chosen).
- ``irradiance``: E/pi (what Cycles' Diffuse direct bake writes), axis ``R G B``.  Attribute
  FLOAT_COLOR (A = 1); EXR ``R G B``.
- ``vector_irradiance``: v_c = integral of L_c V H omega (so E_c(n) = n . v_c), axes ``R G B`` x
  ``X Y Z``, a group per colour: images ``<object>_vector_irradiance_R`` (RGB = x, y, z of the
  red vector), ``_G``, ``_B``; attributes ``sb_vector_irradiance_r``, ``_g``, ``_b``
  FLOAT_VECTOR; EXR ``R.X R.Y R.Z G.X ... B.Z``.
- ``sh1``: band-1 real SH of L V H in Sloan's order (L1m1 is Y_1^-1 = -0.4886 y), axes ``R G B``
  x ``L00 L1m1 L10 L11``, a group per coefficient: images ``<object>_sh1_L00`` ... ``_L11``
  (RGB of one coefficient); attributes ``sb_sh1_l00`` ... FLOAT_VECTOR (RGB in XYZ); EXR
  ``R.L00 R.L1m1 R.L10 R.L11 G.L00 ... B.L11`` (layer = colour channel, channel = coefficient).

With ``irradiance_space = "TANGENT"`` vector irradiance's x, y, z and SH's band-1 directions are
along the orthonormal tangent frame (T', B', N') instead of world X, Y, Z
(``addon/tangent_space.py``).

What the fields are made to express beyond these five (each a field value, not new code paths):
an axis whose length a setting chooses (``Axis.labels`` a function of the settings: SH of N
bands, ``sh_coefficients(N)``; visibility-only ``transfer`` outputs with one axis and no colour);
several single values per file or image (a group axis whose groups hold one value each); other
value ranges and integer encodings (:class:`Encoding`: ``0.5 + 0.5 v`` for a bent normal, the
green channel flipped for DirectX); any colour space; a space conversion per output
(``to_space``, with the setting that chooses the space).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import glossy, sh_layouts, tangent_space
from . import spherical_harmonics as harmonics

COLOURS = ("R", "G", "B")
AXES = ("X", "Y", "Z")
SH_Y00 = 0.5 / math.sqrt(math.pi)           # 0.2820948
SH_Y1 = math.sqrt(3.0 / (4.0 * math.pi))    # 0.4886025: Y1-1 = -SH_Y1 y, Y10 = SH_Y1 z, Y11 = -SH_Y1 x
LINEAR = "Linear Rec.709"                   # the colour space of colour values
DATA = "Non-Color"                          # of everything else


def sh_coefficients(bands: int) -> tuple[str, ...]:
    """Names of the real SH coefficients of bands l = 0 .. bands - 1, m = -l .. l: ``L00``,
    ``L1m1``, ``L10``, ``L11``, ``L2m2``, ..."""
    return tuple(f"L{band}{'m' if m < 0 else ''}{abs(m)}" for band in range(bands) for m in range(-band, band + 1))


SH_COEFFICIENTS = sh_coefficients(2)


def band_one(zeroth: np.ndarray, first: np.ndarray) -> np.ndarray:
    """SH bands 0 and 1 (..., 4) of a function from its integral (...) and first moment (..., 3),
    in Sloan's order: Y00 = SH_Y00, Y1-1 = -SH_Y1 y, Y10 = SH_Y1 z, Y11 = -SH_Y1 x."""
    out = np.empty(np.shape(zeroth) + (4,))
    out[..., 0] = SH_Y00 * zeroth
    out[..., 1] = -SH_Y1 * first[..., 1]
    out[..., 2] = SH_Y1 * first[..., 2]
    out[..., 3] = -SH_Y1 * first[..., 0]
    return out


@dataclass(frozen=True)
class Axis:
    """One axis of an output's values: its name and its labels, or (for a length that a setting
    chooses, e.g. SH bands) a function from the bake's settings to the labels."""

    name: str
    labels: tuple[str, ...] | Callable[[object], tuple[str, ...]]

    def labels_for(self, settings=None) -> tuple[str, ...]:
        if callable(self.labels):
            if settings is None:
                raise ValueError(f"the length of axis {self.name!r} depends on the bake's settings; pass them")
            return tuple(self.labels(settings))
        return self.labels


COLOUR = Axis("colour", COLOURS)
DIRECTION = Axis("direction", AXES)
SH1 = Axis("coefficient", SH_COEFFICIENTS)
#: SH of the bake's order (``sh_bands``), Sloan's names.
SH_N = Axis("coefficient", lambda settings: sh_coefficients(settings.sh_bands))
#: Radiance SH as the bake's ``sh_layout`` stores them (Sloan's, or an engine's).
SH_LAYOUT = Axis("coefficient", lambda settings: sh_layouts.labels(settings.sh_layout, settings.sh_bands))


@dataclass(frozen=True)
class Encoding:
    """How values become the [0, 1] numbers of an integer image (an 8-bit image baked into, a PNG
    preview): ``offset + scale * value``, clipped, the green channel flipped first where
    ``flip_green`` (a DirectX normal map); float images hold the values as they are."""

    name: str
    offset: float = 0.0
    scale: float = 1.0
    flip_green: bool = False

    def encode(self, values: np.ndarray) -> np.ndarray:
        values = np.asarray(values)
        if self.flip_green:
            values = values.copy()
            values[..., 1] = -values[..., 1]
        if self.offset != 0.0 or self.scale != 1.0:
            values = self.offset + self.scale * values
        return np.clip(values, 0.0, 1.0)


CLIP = Encoding("clip")                    # [0, 1] as it is; outside clipped
SIGNED = Encoding("signed", 0.5, 0.5)      # [-1, 1] -> 0.5 + 0.5 v (a normal map, OpenGL's green: Y up)
DIRECTX = Encoding("directx", 0.5, 0.5, flip_green=True)   # a DirectX normal map (green: Y down)
#: How a unit vector may be stored (``bent_normal_encoding``): signed as it is, or as a normal map.
NORMAL_ENCODINGS = {"SIGNED": None, "OPENGL": SIGNED, "DIRECTX": DIRECTX}


@dataclass(frozen=True)
class Preview:
    """How an output is shown (PNG previews, Preview on Model, ``--previews`` pictures): its
    display values (H, W, 3) from a function of its channels (``channel(name)`` -> (H, W)), and
    whether they are colours (sRGB-encoded) or data (``encoding`` applied, no curve)."""

    display: Callable[[Callable[[str], np.ndarray]], np.ndarray]
    srgb: bool = True
    encoding: Encoding = CLIP
    text: str = ""              # what the preview shows, in words


@dataclass
class Moments:
    """What the core integrated at Q shade points, from which every output is derived
    (``addon/core.py``): ``normal`` (Q, 3) unit; ``solid_angle`` (Q,) = integral of V H;
    ``first_moment`` (Q, 3) = integral of V H omega; and where a radiance output was asked for,
    per colour channel ``radiance`` (Q, 3) = integral of L V H, ``first_radiance`` (Q, 3, 3)
    [channel, xyz] = integral of L V H omega, and ``irradiance`` (Q, 3) = E/pi (unclamped); with
    lamps, their part of ``radiance`` and ``first_radiance`` again apart (``lamp_radiance``,
    ``lamp_first_radiance``; None without lamps).
    The SH outputs read ``sh_visibility`` (Q, B^2) = integral of V H Y_lm and ``sh_radiance``
    (Q, 3, B^2) = integral of L V H Y_lm, bands 0 .. B-1 (``addon/sh_moments.py``), for the order
    ``sh_bands`` and ``sh_layout`` asked for; glossy reads ``roughness`` and ``glossy_bands`` (Q,)."""

    normal: np.ndarray
    solid_angle: np.ndarray
    first_moment: np.ndarray
    radiance: np.ndarray | None = None
    first_radiance: np.ndarray | None = None
    irradiance: np.ndarray | None = None
    lamp_radiance: np.ndarray | None = None
    lamp_first_radiance: np.ndarray | None = None
    sh_bands: int = 2
    sh_layout: str = sh_layouts.DEFAULT
    sh_visibility: np.ndarray | None = None
    sh_radiance: np.ndarray | None = None
    roughness: np.ndarray | None = None
    glossy_bands: np.ndarray | None = None

    @classmethod
    def zeros(cls, count: int) -> Moments:
        """A record of ``count`` points with nothing integrated yet, to be filled by :meth:`put_rows`."""
        return cls(normal=np.zeros((count, 3)), solid_angle=np.zeros(count), first_moment=np.zeros((count, 3)))

    def put_rows(self, moments: Moments, rows) -> None:
        """Sets this record's ``rows`` to ``moments``, a record of those points only (a core pass
        over some of the points).  The SH moments, whose width is a pass's order, stay out."""
        for name in ROW_MOMENTS:
            value = getattr(moments, name)
            if value is None:
                continue
            if getattr(self, name) is None:
                setattr(self, name, np.zeros((len(self.solid_angle),) + value.shape[1:]))
            getattr(self, name)[rows] = value


#: The per-point arrays of :class:`Moments` that :meth:`Moments.put_rows` puts together.
ROW_MOMENTS = ("normal", "solid_angle", "first_moment", "radiance", "first_radiance", "irradiance", "lamp_radiance",
               "lamp_first_radiance")


@dataclass(frozen=True)
class Output:
    """One bake output (see the module docstring)."""

    key: str                      # the core's name; ``--outputs`` and ``use_<key>`` use it too
    label: str                    # what the UI calls it
    description: str              # the panel's tooltip
    axes: tuple[Axis, ...]        # the values' axes at a shade point, outermost first (none: a scalar)
    group_axis: int | None        # the axis whose labels name the groups (None: one group)
    value_range: tuple[float, float]
    derive: Callable[[Moments], np.ndarray]   # the values (Q, *axes) from the core's moments
    radiance: bool                # lit by the world and the lamps (else visibility only)
    bounded: bool                 # the AO distance applies (Cycles' AO distance)
    attribute_type: str           # FLOAT_COLOR or FLOAT_VECTOR
    colour_space: str             # of its images: LINEAR (colours) or DATA
    preview: Preview
    integer_encoding: Encoding = CLIP   # into 8-bit images and integer files (then the colour-space curve)
    space_setting: str = ""       # the BakeSettings field that chooses its space ("": world only)
    encoding_setting: str = ""    # the BakeSettings field that chooses how its images and files store it
    encodings: dict | None = None  # that field's values -> Encoding (None: the values as they are)
    to_space: Callable | None = None    # (values, space, SurfaceFrames) -> values in that space
    default: bool = False         # on in a new scene's panel
    sh_bands: Callable[[int], int] | None = None   # SH bands it needs from the core for order N (None: 2)
    settings_used: tuple[str, ...] = ()  # the BakeSettings fields it depends on besides the outputs

    @property
    def property_name(self) -> str:
        """The panel's switch (``scene.silhouette_bake.use_<key>``)."""
        return f"use_{self.key}"

    @property
    def cli_name(self) -> str:
        """The name ``--outputs`` takes (``-`` for ``_`` is accepted too)."""
        return self.key

    @property
    def colour_data(self) -> bool:
        return self.colour_space == LINEAR

    def encoding(self, settings) -> Encoding | None:
        """How its images and files store it under ``settings`` (None: as it is, signed)."""
        if not self.encoding_setting or settings is None:
            return None
        return self.encodings[getattr(settings, self.encoding_setting)]

    def labels(self, settings=None) -> list[tuple[str, ...]]:
        return [axis.labels_for(settings) for axis in self.axes]

    def shape(self, settings=None) -> tuple[int, ...]:
        """The shape of one shade point's values."""
        return tuple(len(labels) for labels in self.labels(settings))

    def channels(self, settings=None) -> tuple[str, ...]:
        """The OpenEXR channel names, in the order of :meth:`exr_values` (``A`` not included)."""
        labels = self.labels(settings)
        if not labels:
            return ("Y",)
        names = [""]
        for axis in labels:
            names = [f"{head}.{label}" if head else label for head in names for label in axis]
        return tuple(names)

    def channel_count(self, settings=None) -> int:
        return len(self.channels(settings))

    def groups(self, settings=None) -> tuple[str, ...]:
        """Image and attribute suffixes; ("",) for a single group."""
        return ("",) if self.group_axis is None else self.labels(settings)[self.group_axis]

    def group_size(self, settings=None) -> int:
        return self.channel_count(settings) // len(self.groups(settings))

    def channel_sources(self, settings=None) -> list[tuple[str, str, int]]:
        """(channel, group, index in the group) for each OpenEXR channel."""
        labels = self.labels(settings)
        out = []
        for flat, name in enumerate(self.channels(settings)):
            index = np.unravel_index(flat, [len(a) for a in labels]) if labels else ()
            if self.group_axis is None:
                out.append((name, "", flat))
                continue
            group = labels[self.group_axis][index[self.group_axis]]
            rest = [i for k, i in enumerate(index) if k != self.group_axis]
            sizes = [len(a) for k, a in enumerate(labels) if k != self.group_axis]
            out.append((name, group, int(np.ravel_multi_index(rest, sizes)) if rest else 0))
        return out

    def image_name(self, base: str, group: str) -> str:
        return f"{base}_{self.key}" + (f"_{group}" if group else "")

    def attribute_name(self, prefix: str, group: str) -> str:
        return f"{prefix}{self.key}" + (f"_{group.lower()}" if group else "")

    def split(self, values: np.ndarray, settings=None) -> dict[str, np.ndarray]:
        """The core's array for this output (Q, *axes) -> {group: (Q, group size) float64}."""
        q = len(values)
        values = np.asarray(values, dtype=np.float64).reshape((q,) + self.shape(settings))
        if self.group_axis is None:
            return {"": values.reshape(q, self.channel_count(settings))}
        before = (slice(None),) * (1 + self.group_axis)
        return {group: values[before + (k,)].reshape(q, self.group_size(settings))
                for k, group in enumerate(self.groups(settings))}

    def exr_values(self, values: np.ndarray, settings=None) -> np.ndarray:
        """The core's array (Q, *axes) -> (Q, channel count) in the order of :meth:`channels`."""
        values = np.asarray(values, dtype=np.float64)
        # Row-major over the axes = the names' order.
        return values.reshape(len(values), self.channel_count(settings))


# --------------------------------------------------------------------------- derivations


def _ao(m: Moments) -> np.ndarray:
    return np.clip(np.einsum("ij,ij->i", m.normal, m.first_moment) / math.pi, 0.0, 1.0)


def _bent_normal(m: Moments) -> np.ndarray:
    length = np.linalg.norm(m.first_moment, axis=1)
    # A fully occluded point has no bent direction; its normal is the defined fallback.
    safe = length > 1e-300
    bent = m.normal.copy()
    bent[safe] = m.first_moment[safe] / length[safe, None]
    return bent


def _irradiance(m: Moments) -> np.ndarray:
    return np.maximum(m.irradiance, 0.0)


def _vector_irradiance(m: Moments) -> np.ndarray:
    return m.first_radiance


def _sh1(m: Moments) -> np.ndarray:
    return band_one(m.radiance, m.first_radiance)


def _transfer(m: Moments) -> np.ndarray:
    return m.sh_visibility[:, :m.sh_bands ** 2]


def _transfer_cosine(m: Moments) -> np.ndarray:
    return harmonics.cosine_product(m.sh_visibility, m.normal, m.sh_bands)


def _sh(m: Moments) -> np.ndarray:
    return sh_layouts.convert(m.sh_radiance[:, :, :m.sh_bands ** 2], m.sh_layout, m.normal)


def _glossy(m: Moments) -> np.ndarray:
    return np.maximum(glossy.shade(m.sh_radiance, m.normal, m.roughness, m.glossy_bands), 0.0)


# --------------------------------------------------------------------------- previews

def _grey(channel) -> np.ndarray:
    return np.repeat(channel("Y")[..., None], 3, axis=2)


def _colours(channel) -> np.ndarray:
    return np.stack([channel(c) for c in COLOURS], axis=2)


def _directions(channel) -> np.ndarray:
    return np.stack([channel(a) for a in AXES], axis=2)


def _largest_irradiance(channel) -> np.ndarray:
    length = [np.sqrt(sum(channel(f"{c}.{a}") ** 2 for a in AXES)) for c in COLOURS]
    return np.stack(length, axis=2) / math.pi


def _hemisphere_mean(channel) -> np.ndarray:
    return np.stack([channel(f"{c}.L00") for c in COLOURS], axis=2) / math.sqrt(math.pi)


def _open_fraction(channel) -> np.ndarray:
    return np.repeat(channel("L00")[..., None] / (2.0 * math.pi * SH_Y00), 3, axis=2)


def _cosine_fraction(channel) -> np.ndarray:
    return np.repeat(channel("L00")[..., None] / (math.pi * SH_Y00), 3, axis=2)


def _layout_mean(channel) -> np.ndarray:
    for label in sh_layouts.MEAN_LABEL.values():  # the layout's first coefficient, whichever it is
        try:
            return np.stack([channel(f"{c}.{label}") for c in COLOURS], axis=2)
        except KeyError:
            continue
    raise KeyError("no first SH coefficient among the channels")


# --------------------------------------------------------------------------- the registry

def _transfer_output(key: str, label: str, description: str, derive, bands, preview: Preview) -> Output:
    """A PRT transfer output: visibility-only SH of the bake's order, one grey value per coefficient."""
    return Output(key, label, description, axes=(SH_N,), group_axis=0, value_range=(-math.inf, math.inf),
                  derive=derive, radiance=False, bounded=False, attribute_type="FLOAT_COLOR", colour_space=DATA,
                  preview=preview, sh_bands=bands, settings_used=("sh_bands", "strip_rule"))


REGISTRY: dict[str, Output] = {output.key: output for output in (
    Output("ao", "Ambient Occlusion",
           "Ambient occlusion: the cosine-weighted visible fraction of the hemisphere, in [0, 1]",
           axes=(), group_axis=None, value_range=(0.0, 1.0), derive=_ao, radiance=False, bounded=True,
           attribute_type="FLOAT_COLOR", colour_space=DATA,
           preview=Preview(_grey, text="grey = AO, sRGB-encoded"), default=True),
    Output("bent_normal", "Bent Normal", "Bent normal: the mean unoccluded direction (a unit vector)",
           axes=(DIRECTION,), group_axis=None, value_range=(-1.0, 1.0), derive=_bent_normal, radiance=False,
           bounded=True, attribute_type="FLOAT_VECTOR", colour_space=DATA,
           preview=Preview(_directions, srgb=False, encoding=SIGNED,
                           text="RGB = 0.5 + 0.5 * xyz, stored as is (data, like a normal map; no sRGB curve)"),
           integer_encoding=SIGNED, space_setting="bent_normal_space", to_space=tangent_space.normal_in_space,
           encoding_setting="bent_normal_encoding", encodings=NORMAL_ENCODINGS),
    Output("irradiance", "Irradiance",
           "Irradiance from the world, divided by pi: what Cycles' Diffuse bake (direct only, no colour) writes",
           axes=(COLOUR,), group_axis=None, value_range=(0.0, math.inf), derive=_irradiance, radiance=True,
           bounded=False, attribute_type="FLOAT_COLOR", colour_space=LINEAR,
           preview=Preview(_colours, text="RGB = E/pi, sRGB-encoded (clipped to [0, 1])")),
    Output("vector_irradiance", "Vector Irradiance",
           "Vector irradiance (3 vectors, one per colour channel): irradiance for any normal n is n . v",
           axes=(COLOUR, DIRECTION), group_axis=0, value_range=(-math.inf, math.inf), derive=_vector_irradiance,
           radiance=True, bounded=False, attribute_type="FLOAT_VECTOR", colour_space=DATA,
           preview=Preview(_largest_irradiance,
                           text="RGB = |v_c| / pi, the largest E/pi over all normal directions, sRGB-encoded"),
           space_setting="irradiance_space", to_space=tangent_space.vectors_in_space),
    Output("sh1", "Spherical Harmonics (L1)",
           "Band-1 spherical harmonics of the visible world radiance (4 RGB coefficients)",
           axes=(COLOUR, SH1), group_axis=1, value_range=(-math.inf, math.inf), derive=_sh1, radiance=True,
           bounded=False, attribute_type="FLOAT_VECTOR", colour_space=DATA,
           preview=Preview(_hemisphere_mean, text="RGB = L00_c / sqrt(pi), the mean of L V H over the hemisphere "
                                                  "(1 for an open white sky), sRGB-encoded"),
           space_setting="irradiance_space", to_space=tangent_space.sh1_in_space),
    _transfer_output("transfer", "PRT Transfer (Visibility)",
                     "Visibility projected onto real SH of the chosen order (the surface blocks its lower half): "
                     "PRT vectors for triple products", _transfer, lambda n: n,
                     Preview(_open_fraction, text="grey = L00 / (2 pi Y00), the visible fraction of the hemisphere")),
    _transfer_output("transfer_cosine", "PRT Transfer (Diffuse)",
                     "Visibility times the clamped cosine projected onto real SH of the chosen order: "
                     "PRT vectors for diffuse relighting", _transfer_cosine, lambda n: n + 1,
                     Preview(_cosine_fraction, text="grey = L00 / (pi Y00): the AO, unbounded")),
    Output("sh", "Spherical Harmonics (any order)",
           "Real SH of the chosen order of the visible radiance, per colour (Sloan's, or an engine's layout)",
           axes=(COLOUR, SH_LAYOUT), group_axis=1, value_range=(-math.inf, math.inf), derive=_sh, radiance=True,
           bounded=False, attribute_type="FLOAT_VECTOR", colour_space=DATA,
           preview=Preview(_layout_mean, text="RGB = the layout's first coefficient (Sloan's L00, Unity's C0, "
                                              "Unreal's V0, Godot's L0), sRGB-encoded"),
           sh_bands=lambda n: n, settings_used=("sh_bands", "sh_layout", "strip_rule")),
    Output("glossy", "Glossy",
           "Glossy light of each material's roughness (GGX, view along the normal: Cycles' Glossy bake, "
           "direct, no colour), from the SH order that roughness needs",
           axes=(COLOUR,), group_axis=None, value_range=(0.0, math.inf), derive=_glossy, radiance=True,
           bounded=False, attribute_type="FLOAT_COLOR", colour_space=LINEAR,
           preview=Preview(_colours, text="RGB = glossy direct light, sRGB-encoded (clipped to [0, 1])"),
           settings_used=("glossy_roughness_source", "glossy_roughness")),
)}


def names() -> tuple[str, ...]:
    """Every output's key, in the registry's order (the order of the panel, files and reports)."""
    return tuple(REGISTRY)


def layout(key: str) -> Output:
    """The registry's entry for ``key``; ValueError naming the known outputs otherwise."""
    try:
        return REGISTRY[key]
    except KeyError:
        raise ValueError(f"unknown output {key!r}; choose from {names()}") from None


def ordered(keys) -> tuple[str, ...]:
    """``keys`` in the registry's order; ValueError for an unknown one."""
    keys = (keys,) if isinstance(keys, str) else tuple(keys)
    unknown = [k for k in keys if k not in REGISTRY]
    if unknown:
        raise ValueError(f"unknown output(s) {unknown}; choose from {names()}")
    return tuple(k for k in REGISTRY if k in keys)


def radiance(keys) -> bool:
    """Whether any of ``keys`` takes the world's and the lamps' light."""
    return any(REGISTRY[k].radiance for k in keys)


def bounded(keys) -> bool:
    """Whether the AO distance applies to any of ``keys``."""
    return any(REGISTRY[k].bounded for k in keys)
