"""Roads: the friction level theta as a function of travelled distance.

``theta`` scales the friction coefficients of the physical tyres (theta = 1 is the
nominal, dry tyre of the paper) and selects the Magic Formula road set.  Presets give the
peak-friction ratio of the road to dry asphalt (the D values of the MathWorks Magic
Formula table: dry 1.0, wet 0.82, snow 0.3, ice 0.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

PRESETS = {"dry": 1.0, "wet": 0.82, "snow": 0.3, "ice": 0.1}


@dataclass(frozen=True)
class Road:
    """Piecewise-constant friction level along the road.

    ``theta(x)`` is ``base`` except on the ``patches`` ``(x_start, x_end, theta)`` (m).
    ``name`` selects the Magic Formula coefficients for the base surface.
    """

    name: str
    base: float
    patches: tuple = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.base) and self.base > 0):
            raise ValueError(f"Road.base = {self.base!r} must be a positive friction level")
        for p in self.patches:
            if len(p) != 3 or not p[0] < p[1] or not p[2] > 0:
                raise ValueError(f"Road patch {p!r} must be (x_start < x_end, theta > 0)")

    def theta(self, x) -> np.ndarray:
        """Friction level at distance(s) x (m)."""
        x = np.asarray(x, dtype=float)
        out = np.full(x.shape, self.base)
        for x0, x1, th in self.patches:
            out = np.where((x >= x0) & (x < x1), th, out)
        return out


def road(name: str, *, jump_at: float = 20.0) -> Road:
    """Preset roads: ``dry``, ``wet``, ``snow``, ``ice``, or ``mu-jump`` (dry, then ice
    from ``jump_at`` metres on)."""
    if name in PRESETS:
        return Road(name, PRESETS[name])
    if name == "mu-jump":
        return Road("dry", PRESETS["dry"], ((jump_at, math.inf, PRESETS["ice"]),))
    raise ValueError(f"unknown road {name!r}; use one of {[*PRESETS, 'mu-jump']}")
