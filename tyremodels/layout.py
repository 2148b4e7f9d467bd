"""Signal layouts: the one declaration of a vector's entries (name, unit, meaning).

Every state, input, parameter and output vector of the testbench is declared once as a
:class:`Layout`; indices, slices, trajectory columns, plot labels and the signal names
of ``control.StateSpace`` objects are derived from it, so no other module needs a
literal index.

>>> L = Layout([("v", "m/s", "vehicle speed"), ("omega", "rad/s", "wheel speed")])
>>> L.index("omega"), L.columns()
(1, ['v [m/s]', 'omega [rad/s]'])
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Signal:
    """One entry of a layout: ``name`` (identifier, may contain dots for groups such as
    ``front.zx``), SI ``unit`` and a one-line ``description``; ``default`` is used by
    parameter layouts (nominal value)."""

    name: str
    unit: str
    description: str = ""
    default: float = 0.0


class Layout:
    """Ordered, named entries of a vector.

    Parameters
    ----------
    signals : iterable of Signal or tuples ``(name, unit[, description[, default]])``
    """

    __slots__ = ("signals", "_index", "_names")

    def __init__(self, signals: Iterable = ()):
        sig = tuple(s if isinstance(s, Signal) else Signal(*s) for s in signals)
        names = [s.name for s in sig]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"Layout: duplicate names {sorted(dup)}")
        self.signals = sig
        self._index = {n: i for i, n in enumerate(names)}
        self._names = tuple(names)  # read in every filter update: built once

    # -- basic protocol -------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.signals)

    def __iter__(self):
        return iter(self.signals)

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def __add__(self, other: Layout) -> Layout:
        return Layout(self.signals + other.signals)

    def __eq__(self, other) -> bool:
        return isinstance(other, Layout) and self.signals == other.signals

    def __hash__(self) -> int:
        return hash(self.signals)

    def __repr__(self) -> str:
        return "Layout(" + ", ".join(f"{s.name} [{s.unit}]" for s in self.signals) + ")"

    # -- derived views --------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        return self._names

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(s.unit for s in self.signals)

    @property
    def defaults(self) -> np.ndarray:
        return np.array([s.default for s in self.signals], dtype=float)

    def index(self, name: str) -> int:
        """Position of ``name``; a ``KeyError`` lists the valid names."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"{name!r} is not in the layout; names: {list(self._index)}") from None

    def indices(self, names: Iterable[str]) -> list[int]:
        return [self.index(n) for n in names]

    def unit(self, name: str) -> str:
        return self.signals[self.index(name)].unit

    def group(self, prefix: str) -> slice:
        """Slice of the entries whose names start with ``prefix + '.'`` (contiguous)."""
        idx = [i for i, s in enumerate(self.signals) if s.name.startswith(prefix + ".")]
        if not idx:
            return slice(0, 0)
        if idx != list(range(idx[0], idx[-1] + 1)):
            raise ValueError(f"Layout.group: entries of {prefix!r} are not contiguous")
        return slice(idx[0], idx[-1] + 1)

    def prefixed(self, prefix: str) -> Layout:
        """The same entries named ``prefix.name``."""
        return Layout(Signal(f"{prefix}.{s.name}", s.unit, s.description, s.default)
                      for s in self.signals)

    def column(self, name: str) -> str:
        """Table column of an entry: ``"name [unit]"``."""
        return f"{name} [{self.unit(name)}]"

    def columns(self, prefix: str = "") -> list[str]:
        """Table columns ``"prefix + name [unit]"`` in order."""
        return [f"{prefix}{s.name} [{s.unit}]" for s in self.signals]

    def label(self, name: str) -> str:
        """Plot axis label ``"description (unit)"`` (the name if there is no description)."""
        s = self.signals[self.index(name)]
        return f"{s.description or s.name} ({s.unit})"

    # -- vectors ----------------------------------------------------------------------
    def vector(self, values: Mapping[str, float] | None = None, **kw) -> np.ndarray:
        """Vector from named values; unnamed entries take their default."""
        vals = dict(values or {}, **kw)
        unknown = set(vals) - set(self._index)
        if unknown:
            raise KeyError(f"unknown names {sorted(unknown)}; names: {list(self._index)}")
        out = self.defaults
        for k, v in vals.items():
            out[self._index[k]] = v
        return out

    def unpack(self, x) -> dict[str, float]:
        """``{name: value}`` of a numeric vector."""
        x = np.asarray(x, dtype=float).ravel()
        return {s.name: float(v) for s, v in zip(self.signals, x, strict=True)}

    def check(self, x, owner: str, what: str = "vector") -> np.ndarray:
        """``x`` as a float array of this layout's length with finite entries, or a
        ``ValueError`` naming the owner, the expected length and the bad entry."""
        try:
            arr = np.asarray(x, dtype=float).ravel()
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{owner}: {what} must be numeric, got {x!r}") from exc
        if arr.size != len(self):
            names = ", ".join(self.names[:12]) + (", ..." if len(self) > 12 else "")
            raise ValueError(f"{owner}: {what} has {arr.size} entries; expected {len(self)} "
                             f"({names or 'none'})")
        if not np.all(np.isfinite(arr)):
            i = int(np.argmax(~np.isfinite(arr)))
            raise ValueError(f"{owner}: {what} entry {self.signals[i].name} = {arr[i]} is not finite")
        return arr
