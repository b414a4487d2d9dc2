"""Lamps for the core, in Blender's terms and Cycles' units (pure Python and numpy, no ``bpy``).

    from addon.lights import Sun, PointLight, SpotLight, AreaLight, EmissivePolygon
    scene.integrate(points, normals, outputs=("irradiance",), environment=(0, 0, 0),
                    lights=[Sun(direction=(0, 0, -1), strength=3.0, angle=math.radians(2)),
                            PointLight(position=(0, 0, 2), power=100.0, radius=0.1)])

Each class holds a lamp's Blender settings (the light's energy, colour, radius, angle, shape and
sizes, spread, spot size and blend, Normalize, its object's 3x3 matrix) and :meth:`native` turns
them into the radiance over the lamp's region that Cycles gives it. The conventions, measured with
bpy 5.0.1 (Cycles, CPU; E/pi written by the Diffuse direct bake on a white plane, black world;
``tests/test_cycles_conventions.py`` re-checks each) and matching Cycles' ``scene/light.cpp``:

- **Sun** (strength S in W/m^2, angle = the disk's full angular diameter): a cap of half-angle
  angle/2 with radiance S / (pi sin^2(angle/2)) (Normalize on, the default), so that it gives
  irradiance S at normal incidence whatever its angle; with Normalize off the radiance is S
  itself. A sun of strength 3 overhead bakes 3/pi = 0.9549 at angles 0, 30 and 90 degrees; tilted
  70 degrees with a 60 degree angle (partly below the horizon) 0.3348 (cap integral 0.3348).
- **Point** (power P in W, radius r): with no radius an intensity P / (4 pi) W/sr, E/pi =
  P cos / (4 pi^2 d^2) (100 W at 2 m: 0.6332). With a radius the radiance is P / (4 pi^2 r^2)
  (Normalize off: P / pi) over a *disk of radius r facing the shade point* when Soft Falloff is on
  (the default; Cycles' "point light with ad-hoc radius"): E/pi = P / (4 pi^2 (d^2 + r^2)) on the
  axis (r = 0.5: 0.5959, r = 1.5: 0.4052); and over the *sphere* of radius r when it is off
  (0.6332 for r = 0.5 and 1.5, as the point). A shade point inside a sphere lamp sees its
  radiance over the whole hemisphere (r = 3 at 2 m: 0.2814 = P / (4 pi^2 r^2)).
- **Spot**: a point lamp (the same disk or sphere) times smoothstep((cos a - cos(size/2)) /
  ((1 - cos(size/2)) blend)), a the angle between the spot's axis and the direction from the
  lamp through the point on the lamp seen; with blend 0 a hard cone. The angle is measured after
  the object's inverse matrix, so a non-uniformly scaled spot has an elliptic cone (scaled 2x in
  x, a point 40 degrees off the axis of a 60 degree spot is lit: 1.139). Cycles ignores Square.
- **Area** (power P, size, size_y, the object's scale): one-sided, emitting along the object's -Z.
  Radiance P / (pi A) with A the area (square, rectangle: u v; disk, ellipse: pi u v / 4), with
  Normalize off P / pi. 1 x 1 m at 2 m: 2.339 (Lambert 2.3389); 1 x 0.5 rectangle: 2.408; disk of
  1 m: 2.384; scaled 2x: 2.107. Spread s < 180 degrees attenuates by max((tan(s/2) - tan a) /
  (tan(s/2) - s/2), 0), a the angle from the lamp's normal (90 degrees: 8.849, integral 8.852;
  30 degrees: 31.71, integral 31.73); spread 0 is a collimated beam of irradiance P / A (31.83 =
  100 / pi at 1 m^2).
- **Colour and strength**: radiance x colour x 2^exposure x (the blackbody colour of Temperature
  when Use Temperature is on): exposure -1 halves, 3000 K multiplies by its temperature_color.
  A light's own node tree multiplies by its Emission node's colour x strength (strength 2:
  twice). Diffuse Factor (an EEVEE setting) changes nothing in Cycles.
- **Visibility**: Ray Visibility > Diffuse off: no light in the bake; Cast Shadow (use_shadow)
  off: no shadow.
- **Emission on meshes**: an Emission shader of strength s and colour c is radiance s c on both
  sides of every face (a 1 x 1 m quad of strength 5 at 2 m: 0.3673 facing the plane and 0.3674
  facing away; Lambert 0.3674).
"""
from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass, field, fields

import numpy as np

__all__ = ["Sun", "PointLight", "SpotLight", "AreaLight", "EmissivePolygon", "NativeLight", "SbLight", "LIGHT_TYPES",
           "AREA_SHAPES", "native_lights"]

AREA_SHAPES = ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")

# Kinds and flags of sb_light (native/include/silhouette/silhouette.h).
DISTANT, SPHERE, DISK, RECTANGLE, ELLIPSE, POLYGON = range(6)
CAST_SHADOW, TWO_SIDED, SPOT, SPREAD = 1, 2, 4, 8


def _c(ctype) -> dict:
    """A NativeLight field's metadata: its C type in sb_light."""
    return {"c_type": ctype}


def _zeros():
    return np.zeros(3)


@dataclass
class NativeLight:
    """A lamp as the core takes it (radiance over its region, world space): the fields of sb_light
    (native/include/silhouette/silhouette.h, which says what each means), in its order and with
    its C types (:class:`SbLight`, the ctypes mirror, is made from them), numpy-valued here; a
    polygon's ``vertices`` stand for sb_light's ``first_vertex`` and ``vertex_count``."""

    kind: int = field(metadata=_c(ctypes.c_int32))
    flags: int = field(metadata=_c(ctypes.c_int32))
    radiance: np.ndarray = field(metadata=_c(ctypes.c_double * 3))
    position: np.ndarray = field(default_factory=_zeros, metadata=_c(ctypes.c_double * 3))
    direction: np.ndarray = field(default_factory=_zeros, metadata=_c(ctypes.c_double * 3))
    axis_u: np.ndarray = field(default_factory=_zeros, metadata=_c(ctypes.c_double * 3))
    axis_v: np.ndarray = field(default_factory=_zeros, metadata=_c(ctypes.c_double * 3))
    radius: float = field(default=0.0, metadata=_c(ctypes.c_double))
    spot_rows: np.ndarray = field(default_factory=lambda: np.eye(3), metadata=_c(ctypes.c_double * 9))
    spot_cos_half: float = field(default=0.0, metadata=_c(ctypes.c_double))
    spot_smooth: float = field(default=0.0, metadata=_c(ctypes.c_double))
    spread_tan_half: float = field(default=0.0, metadata=_c(ctypes.c_double))
    spread_normalisation: float = field(default=0.0, metadata=_c(ctypes.c_double))
    vertices: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


#: The fields of sb_light that place a polygon's vertices in the lamp vertex array.
_VERTEX_RANGE = [("first_vertex", ctypes.c_int64), ("vertex_count", ctypes.c_int64)]


class SbLight(ctypes.Structure):
    """sb_light of silhouette.h, made from NativeLight's fields (tests/test_abi_layout.py checks
    its sizes and offsets against the header's)."""

    _fields_ = [(f.name, f.metadata["c_type"]) for f in fields(NativeLight) if "c_type" in f.metadata] + _VERTEX_RANGE

    def fill(self, light: NativeLight, first_vertex: int) -> None:
        """This record from ``light``, its polygon's vertices at ``first_vertex`` of the vertex array."""
        for name, ctype in self._fields_:
            if name in ("first_vertex", "vertex_count"):
                continue
            value = getattr(light, name)
            if issubclass(ctype, ctypes.Array):
                getattr(self, name)[:] = [float(x) for x in np.asarray(value, np.float64).reshape(ctype._length_)]
            else:
                setattr(self, name, value)
        self.first_vertex, self.vertex_count = first_vertex, len(light.vertices)


def _vector(value, what: str, length: int = 3) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be {length} numbers, got {value!r}") from None
    if array.shape != (length,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{what} must be {length} finite numbers, got {value!r}")
    return array


def _number(value, what: str, low: float = 0.0, high: float = math.inf) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number, got {value!r}") from None
    # Blender stores angles in single precision: its pi (spread, sun angle, spot size) is 3.1415927.
    if math.isfinite(high) and high < number <= high * (1 + 1e-6):
        number = high
    if not (math.isfinite(number) and low <= number <= high):
        raise ValueError(f"{what} must be in [{low}, {high}], got {value!r}")
    return number


def _colour(value, what: str) -> np.ndarray:
    colour = _vector(value, what)
    if np.any(colour < 0):
        raise ValueError(f"{what} must not be negative, got {value!r}")
    return colour


def _matrix(value, what: str) -> np.ndarray:
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a 3x3 (or 4x4) matrix") from None
    if m.shape == (4, 4):
        m = m[:3, :3]
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise ValueError(f"{what} must be a finite 3x3 (or 4x4) matrix, got shape {m.shape}")
    if abs(np.linalg.det(m)) < 1e-300:
        raise ValueError(f"{what} is singular")
    return m


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    length = float(np.linalg.norm(v))
    if not length > 0:
        raise ValueError(f"{what} must not be zero")
    return v / length


@dataclass(frozen=True)
class Sun:
    """A sun lamp: ``direction`` is where its light travels (a Blender sun's local -Z in world
    space); ``strength`` in W/m^2; ``angle`` the sun disk's full angular diameter (radians)."""

    direction: tuple = (0.0, 0.0, -1.0)
    strength: float = 1.0
    angle: float = 0.0
    colour: tuple = (1.0, 1.0, 1.0)
    cast_shadow: bool = True
    normalize: bool = True

    def native(self) -> list[NativeLight]:
        direction = _unit(_vector(self.direction, "direction"), "direction")
        strength = _number(self.strength, "strength")
        angle = _number(self.angle, "angle", 0.0, math.pi)
        half = 0.5 * angle
        scale = strength / (math.pi * math.sin(half) ** 2) if half > 0 and self.normalize else strength
        return [NativeLight(DISTANT, CAST_SHADOW if self.cast_shadow else 0, _colour(self.colour, "colour") * scale,
                            direction=-direction, radius=half)]


@dataclass(frozen=True)
class PointLight:
    """A point lamp: ``power`` in W, ``radius`` (Blender's Radius, shadow_soft_size) in metres,
    ``soft_falloff`` as Blender's Soft Falloff (a disk facing the point instead of a sphere)."""

    position: tuple = (0.0, 0.0, 0.0)
    power: float = 1000.0
    radius: float = 0.0
    soft_falloff: bool = True
    colour: tuple = (1.0, 1.0, 1.0)
    cast_shadow: bool = True
    normalize: bool = True

    def _base(self, what: str = "") -> NativeLight:
        position = _vector(self.position, "position")
        power = _number(self.power, "power")
        radius = _number(self.radius, "radius")
        colour = _colour(self.colour, "colour")
        kind = DISK if self.soft_falloff else SPHERE
        if radius == 0.0:
            scale = power / (4.0 * math.pi)  # an intensity, W/sr
        elif self.normalize:
            scale = power / (4.0 * math.pi ** 2 * radius ** 2)
        else:
            scale = power / math.pi
        return NativeLight(kind, CAST_SHADOW if self.cast_shadow else 0, colour * scale, position=position,
                           radius=radius)

    def native(self) -> list[NativeLight]:
        return [self._base()]


@dataclass(frozen=True)
class SpotLight(PointLight):
    """A spot lamp: a point lamp whose light is limited to a cone along the object's -Z.
    ``matrix``: the object's world matrix (3x3 or 4x4; its scale shapes the cone); ``spot_size``
    the cone's full angle (radians), ``spot_blend`` in [0, 1]."""

    matrix: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    spot_size: float = math.radians(45.0)
    spot_blend: float = 0.15

    def native(self) -> list[NativeLight]:
        light = self._base()
        matrix = _matrix(self.matrix, "matrix")
        size = _number(self.spot_size, "spot_size", 0.0, math.pi)
        blend = _number(self.spot_blend, "spot_blend", 0.0, 1.0)
        cos_half = math.cos(0.5 * size)
        light.flags |= SPOT
        # Cycles measures the angle in the lamp's own frame: directions through the inverse matrix.
        light.spot_rows = np.linalg.inv(matrix)
        light.spot_cos_half = cos_half
        light.spot_smooth = 1.0 / ((1.0 - cos_half) * blend) if blend > 0 and cos_half < 1 else 0.0
        return [light]


@dataclass(frozen=True)
class AreaLight:
    """An area lamp: ``power`` in W; ``shape`` one of AREA_SHAPES; ``size`` (and ``size_y`` for
    RECTANGLE and ELLIPSE) in the object's units; ``matrix`` the object's world matrix (its x and y
    axes span the lamp, it emits along -z); ``spread`` the full spread angle (pi: none)."""

    position: tuple = (0.0, 0.0, 0.0)
    matrix: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    power: float = 1000.0
    shape: str = "SQUARE"
    size: float = 1.0
    size_y: float = 1.0
    spread: float = math.pi
    colour: tuple = (1.0, 1.0, 1.0)
    cast_shadow: bool = True
    normalize: bool = True

    def native(self) -> list[NativeLight]:
        if self.shape not in AREA_SHAPES:
            raise ValueError(f"shape must be one of {AREA_SHAPES}, got {self.shape!r}")
        position = _vector(self.position, "position")
        matrix = _matrix(self.matrix, "matrix")
        power = _number(self.power, "power")
        size = _number(self.size, "size")
        size_y = size if self.shape in ("SQUARE", "DISK") else _number(self.size_y, "size_y")
        spread = _number(self.spread, "spread", 0.0, math.pi)
        colour = _colour(self.colour, "colour")
        axis_u = matrix[:, 0] * (0.5 * size)
        axis_v = matrix[:, 1] * (0.5 * size_y)
        lu, lv = float(np.linalg.norm(axis_u)), float(np.linalg.norm(axis_v))
        if not (lu > 0 and lv > 0):
            return []  # no area: no light
        # Blender's matrices are single precision: axes meet at right angles to about 1e-7.
        if abs(float(axis_u @ axis_v)) > 1e-5 * lu * lv:
            raise ValueError("matrix: an area lamp's x and y axes must be perpendicular (the object is sheared)")
        axis_v = axis_v - (axis_v @ axis_u) / (lu * lu) * axis_u
        ellipse = self.shape in ("DISK", "ELLIPSE")
        area = 4.0 * lu * lv * (math.pi / 4.0 if ellipse else 1.0)
        light = NativeLight(ELLIPSE if ellipse else RECTANGLE, CAST_SHADOW if self.cast_shadow else 0, colour,
                            position=position, direction=_unit(-matrix[:, 2], "matrix z axis"), axis_u=axis_u,
                            axis_v=axis_v)
        inverse_area = 1.0 / area if self.normalize else 1.0
        if spread <= 0.0:
            # Collimated: irradiance P / A across the beam.
            light.flags |= SPREAD
            light.radiance = colour * power * inverse_area
            return [light]
        light.radiance = colour * (power * inverse_area / math.pi)
        if spread < math.pi:
            half = 0.5 * spread
            tan_half = math.tan(half)
            light.flags |= SPREAD
            light.spread_tan_half = tan_half
            # Cycles' normalisation: the integral of cos x (1 - tan x / tan h) sin x over [0, h], over
            # tan h, is (tan h - h) / tan h; third-order Taylor below 0.05 rad, as Cycles.
            light.spread_normalisation = 1.0 / (tan_half - half) if half > 0.05 else 3.0 / half ** 3
        return [light]


@dataclass(frozen=True)
class EmissivePolygon:
    """A planar convex polygon of constant emitted radiance (W/m^2/sr, linear RGB): an emissive
    face. ``vertices`` (N, 3) world space; Cycles' emission is two-sided."""

    vertices: tuple = ()
    radiance: tuple = (1.0, 1.0, 1.0)
    two_sided: bool = True
    cast_shadow: bool = True

    def native(self) -> list[NativeLight]:
        try:
            vertices = np.asarray(self.vertices, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError("vertices must be an (N, 3) array") from None
        if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) < 3 or not np.all(np.isfinite(vertices)):
            raise ValueError(f"vertices must be a finite (N >= 3, 3) array, got shape {vertices.shape}")
        radiance = _colour(self.radiance, "radiance")
        flags = (CAST_SHADOW if self.cast_shadow else 0) | (TWO_SIDED if self.two_sided else 0)
        return [NativeLight(POLYGON, flags, radiance, vertices=vertices.copy())]


LIGHT_TYPES = (Sun, PointLight, SpotLight, AreaLight, EmissivePolygon)


def native_lights(lights) -> list[NativeLight]:
    """The core's lamps for a sequence of lamp objects (ValueError naming ``lights[i]``); lamps
    with no radiance are left out."""
    if lights is None:
        return []
    if isinstance(lights, LIGHT_TYPES):
        lights = [lights]
    try:
        items = list(lights)
    except TypeError:
        raise ValueError(f"lights must be None or a sequence of {', '.join(t.__name__ for t in LIGHT_TYPES)}") from None
    out = []
    for i, light in enumerate(items):
        if not isinstance(light, LIGHT_TYPES):
            raise ValueError(f"lights[{i}] is a {type(light).__name__}; use one of "
                             f"{', '.join(t.__name__ for t in LIGHT_TYPES)}")
        try:
            converted = light.native()
        except ValueError as error:
            raise ValueError(f"lights[{i}] ({type(light).__name__}): {error}") from None
        out.extend(n for n in converted if np.any(n.radiance > 0))
    return out
