"""The encoded domain of the core: one integer coordinate on a grid of levels × continuous ones.

A point θ = (k, c_1, …, c_d) with integer k ∈ [k_lo, k_hi] and c_i ∈ [lo_i, hi_i] is encoded as
x ∈ [0, 1]^(d+1): ``x_0 = (k − k_lo)/(k_hi − k_lo)`` on the grid :attr:`Space.levels` and each
continuous coordinate mapped linearly. The core (model, posterior, acquisition) works on x only;
what θ means (ATOMICA's m, T, δ_opt) is :mod:`tuning.space`'s business.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

DIM = 3  # encoded dimensions of the tuning domain (m, T, δ_opt): the model's input width


@dataclass(frozen=True)
class Space:
    """Integer range × continuous ranges ↔ [0, 1]^dim."""

    int_range: tuple[int, int]  # inclusive range of the integer coordinate
    ranges: tuple[tuple[float, float], ...]  # (lo, hi) of each continuous coordinate
    int_name: str = "k"  # how errors name the integer coordinate

    @property
    def dim(self) -> int:
        """Encoded dimensions."""
        return 1 + len(self.ranges)

    @property
    def values(self) -> tuple[int, ...]:
        """Admissible values of the integer coordinate."""
        return tuple(range(self.int_range[0], self.int_range[1] + 1))

    def encode_int(self, k: int) -> float:
        """Encoded coordinate of integer value ``k`` in [0, 1]."""
        if k not in self.values:
            raise ValueError(f"{self.int_name}: expected one of {self.values}, got {k!r}")
        lo, hi = self.int_range
        return (k - lo) / (hi - lo)

    @property
    def levels(self) -> tuple[float, ...]:
        """Grid of x_0: the encoded admissible integer values."""
        return tuple(self.encode_int(k) for k in self.values)

    def encode(self, k: int, continuous: Sequence[float]) -> np.ndarray:
        """(k, c) → x ∈ [0, 1]^dim (shape (dim,))."""
        return np.array(
            [self.encode_int(k)]
            + [(c - lo) / (hi - lo) for c, (lo, hi) in zip(continuous, self.ranges, strict=True)]
        )

    def decode(self, x: np.ndarray) -> tuple[int, list[float]]:
        """Decode x → (k, c): x clipped to [0, 1], k rounded to a level, c clipped to its range."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.dim,) or not np.all(np.isfinite(x)):
            raise ValueError(f"x: expected {self.dim} finite coordinates, got {x!r}")
        x = np.clip(x, 0.0, 1.0)
        lo, hi = self.int_range
        k = int(round(lo + x[0] * (hi - lo)))
        continuous = [
            float(min(max(c_lo + xi * (c_hi - c_lo), c_lo), c_hi))
            for xi, (c_lo, c_hi) in zip(x[1:], self.ranges, strict=True)
        ]
        return k, continuous
