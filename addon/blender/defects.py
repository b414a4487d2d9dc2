"""A bake's geometry checks, between the export and the shade points (``addon/mesh_checks.py`` does
the numpy work): which triangles of the targets and sources cannot be baked, the plan's notes on
the surfaces that hold the shade points and on objects scaled 0, and where points lifted by the
shadow terminator offset are integrated from.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .. import mesh_checks
from . import export
from .errors import BakeError


def checked_surface(obj, mesh, uv, terminator_offset: float, limit, left_out: dict, notes: list | None,
                    role: str = "target"):
    """``obj``'s SurfaceMesh (``export.checked_surface_mesh``) with the triangles it cannot bake
    marked and recorded in ``left_out`` ({(name, role): GeometryDefect}); where it holds the shade
    points (``notes`` not None) what bakes otherwise than in Cycles is noted there.  BakeError with
    the one line to show when no triangle is left.  A source's results go to its target, so its
    surface needs no face corners of its own (``corners`` of ``export.checked_surface_mesh``)."""
    surface, check = export.checked_surface_mesh(mesh, obj.matrix_world, uv, terminator_offset, limit,
                                                 corners=role != "source")
    mesh_checks.merge_defect(left_out, obj.name, role, check)
    if notes is not None:
        notes.extend(shading_notes(obj.name, surface))
    if not check.usable.any():
        flat = " (the object's scale is 0 on an axis)" if export.flat_axes(obj.matrix_world) else ""
        raise BakeError(f"'{obj.name}' has no faces that can be baked{flat}: "
                         + "; ".join(f"{count:,} triangles with {why}" for why, count in check.reasons.items()))
    return surface


def shading_notes(name: str, surface) -> list[str]:
    """mesh_checks.shading_notes of the usable triangles of a SurfaceMesh that holds shade points."""
    usable = surface.usable_subset()
    # Every triangle usable (a sculpt's millions, as a rule): read them without a copy of the indices.
    rows = slice(None) if usable is None or len(usable) == surface.triangle_count else usable
    flat = surface.triangle_flat
    smooth = np.ones(surface.triangle_count, bool)[rows] if flat is None else ~flat[rows]
    return mesh_checks.shading_notes(name, surface.positions, surface.triangle_vertices[rows], surface.loop_normals,
                                     surface.triangle_loops[rows], smooth, surface.mirrored)


def flattened_notes(occluders, targets) -> list[str]:
    """The plan's notes on the occluders and targets scaled 0 on some axis."""
    found = dict(occluders.flattened)
    for obj in targets:
        if export.flat_axes(obj.matrix_world):
            found.setdefault(obj.name, export.flat_axes(obj.matrix_world))
    return [mesh_checks.flattened_note(name, axes) for name, axes in found.items()]


def cleared_lifts(scene_of, points, threads=None):
    """``points`` (ShadePoints, one tile's) where the core integrates them: each point lifted off its
    face by the shadow terminator offset is kept from passing through another surface
    (``core.Scene.clear_lifts``; a foot vertex a hair above the floor stays above it).
    ``scene_of()`` gives the core's Scene of the occluders; it is called only where some point is
    lifted.  Each point's result is its own, so tile by tile clears as one pass would."""
    if not len(points) or not np.any(points.position != points.surface_position):
        return points
    cleared = scene_of().clear_lifts(points.surface_position, points.position, threads=threads)[0]
    return dataclasses.replace(points, position=cleared)


def nothing_baked_note(work) -> str:
    """The plan's note on a target that got no shade point."""
    if work.kind == "IMAGE":
        size = " + ".join(f"{t.width}x{t.height}" for t in work.texture_sets)
        return (f"'{work.object_name}': its UV map '{work.uv_map}' covers no texel centre of the {size} image, so "
                "nothing is baked into it (UV triangles without area, or outside the image's UV square)")
    return f"'{work.object_name}': no face corner can be baked, so its attributes stay 0"
