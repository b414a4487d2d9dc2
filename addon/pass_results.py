"""How one pass of the core over some of a job's points becomes the job's results: its derived
outputs and moment records put in place (whole, or at the pass's rows), and the radiance moments
filled in from the world's tables or a uniform colour, plus the lamps'."""
from __future__ import annotations

import math

import numpy as np

from . import outputs as registry


def place_outputs(result: dict, derived: dict, rows, count: int) -> None:
    """Puts one pass's outputs into the result: whole, or (a pass over some points) at its rows."""
    for name, values in derived.items():
        if rows is None:
            result[name] = values
            continue
        if name not in result:
            result[name] = np.zeros((count,) + values.shape[1:], values.dtype)
        result[name][rows] = values


def place_moments(records: dict, outputs, moments, rows, count: int) -> None:
    """return_moments: one pass's record for its outputs, whole or (a pass over some points) at
    its rows of a record over all of them."""
    if rows is None:
        records.update(dict.fromkeys(outputs, moments))
        return
    if outputs[0] not in records:
        records.update(dict.fromkeys(outputs, registry.Moments.zeros(count)))
    records[outputs[0]].put_rows(moments, rows)


def fill_radiance_moments(moments, radiance, colour, lamps) -> None:
    """Fills in the radiance moments: the world's (from the tables, or a uniform colour times the
    visibility moments), plus the lamps'."""
    n, solid_angle, first_moment = moments.normal, moments.solid_angle, moments.first_moment
    if radiance is not None:
        moment0 = radiance[:, 0::4]                                   # (Q, 3)
        moment1 = np.stack([radiance[:, 4 * c + 1:4 * c + 4] for c in range(3)], axis=1)  # (Q, 3, 3)
        irradiance = np.einsum("qcj,qj->qc", moment1, n) / math.pi
    else:
        moment0 = solid_angle[:, None] * colour[None, :]
        moment1 = colour[None, :, None] * first_moment[:, None, :]
        # colour x (n . first moment / pi): the cosine-weighted fraction first, so a huge colour
        # cannot overflow on the way.
        irradiance = colour[None, :] * (np.einsum("qj,qj->q", n, first_moment) / math.pi)[:, None]
    if lamps is not None:
        lamp0 = lamps[:, 0::4]
        lamp1 = np.stack([lamps[:, 4 * c + 1:4 * c + 4] for c in range(3)], axis=1)
        moment0 = moment0 + lamp0
        moment1 = moment1 + lamp1
        irradiance = irradiance + np.einsum("qcj,qj->qc", lamp1, n) / math.pi
        moments.lamp_radiance, moments.lamp_first_radiance = lamp0, lamp1
    moments.radiance, moments.first_radiance, moments.irradiance = moment0, moment1, irradiance
