"""The θ grid of a table and the rule that maps a proposed θ to a grid point.

The grid is a product: every m of :data:`tuning.space.M_VALUES` × ``n_T`` values of T × ``n_δ``
values of δ_opt, evenly spaced over the domain with both ends included. A proposed θ is snapped to
the *nearest grid point in the encoded space* (:mod:`tuning.space`: each coordinate scaled to
[0, 1]); on a product grid that is the nearest value per coordinate (ties to the lower value).

Why nearest and not an acquisition restricted to the grid: the rule applies the same to every
optimiser (the project's approaches, random search, Optuna's samplers) without touching any of
them, so a table campaign runs exactly the code a MuJoCo campaign runs; and the campaign stores
the snapped θ, so its models see the θ that was "flown". The price is that an optimiser can
propose distinct θ in one cell and get the same row twice, which a restricted acquisition would
avoid; on a grid of 12 values per axis a cell is 0.155 s of T and 0.017 s of δ_opt wide.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjswarm.atomica.params import DELTA_RANGE, T_RANGE, PlannerParams
from tuning.space import M_VALUES

DECIMALS = 6  # grid values are rounded to 1 µs so that they print and compare as written


@dataclass(frozen=True)
class Grid:
    """m values × T values (s) × δ_opt values (s), each ascending."""

    m_values: tuple[int, ...]
    t_values: tuple[float, ...]  # s
    delta_values: tuple[float, ...]  # s

    @classmethod
    def even(cls, n_t: int, n_delta: int, m_values: tuple[int, ...] = M_VALUES) -> Grid:
        """``m_values`` × ``n_t`` evenly spaced T × ``n_delta`` evenly spaced δ_opt, ends included.

        A table for the benchmark covers every m (the default); fewer are for small tests.
        """
        if not m_values or any(m not in M_VALUES for m in m_values):
            raise ValueError(f"--m: expected values of {list(M_VALUES)}, got {list(m_values)}")
        for name, n in (("--n-T", n_t), ("--n-delta", n_delta)):
            if not (isinstance(n, int) and n >= 2):
                raise ValueError(f"{name}: expected an integer ≥ 2, got {n!r}")
        return cls(
            tuple(sorted(set(m_values))),
            tuple(round(float(v), DECIMALS) for v in np.linspace(*T_RANGE, n_t)),
            tuple(round(float(v), DECIMALS) for v in np.linspace(*DELTA_RANGE, n_delta)),
        )

    @property
    def shape(self) -> tuple[int, int, int]:
        """(n_m, n_T, n_δ)."""
        return len(self.m_values), len(self.t_values), len(self.delta_values)

    @property
    def size(self) -> int:
        """Grid points (θ), per task."""
        n_m, n_t, n_d = self.shape
        return n_m * n_t * n_d

    def params(self, i: int, j: int, k: int) -> PlannerParams:
        """θ at indices (m index, T index, δ index)."""
        return PlannerParams(m=self.m_values[i], T=self.t_values[j], delta_opt=self.delta_values[k])

    def points(self) -> list[tuple[int, int, int]]:
        """Every index triple in C order (m slowest, δ fastest)."""
        n_m, n_t, n_d = self.shape
        return [(i, j, k) for i in range(n_m) for j in range(n_t) for k in range(n_d)]

    def index(self, params: PlannerParams) -> tuple[int, int, int]:
        """Indices of the grid point nearest to θ in the encoded space (see module docstring)."""
        return (
            _nearest(self.m_values, params.m),
            _nearest(self.t_values, params.T),
            _nearest(self.delta_values, params.delta_opt),
        )

    def nearest(self, params: PlannerParams) -> PlannerParams:
        """The grid point nearest to θ (θ itself if it is one)."""
        return self.params(*self.index(params))

    def to_dict(self) -> dict[str, list[float]]:
        """JSON form (stored in the table's meta)."""
        return {
            "m": list(self.m_values),
            "T": list(self.t_values),
            "delta_opt": list(self.delta_values),
        }

    @classmethod
    def from_dict(cls, data: dict[str, list[float]]) -> Grid:
        """Inverse of :meth:`to_dict`; raises ValueError on a malformed grid."""
        try:
            grid = cls(
                tuple(int(v) for v in data["m"]),
                tuple(float(v) for v in data["T"]),
                tuple(float(v) for v in data["delta_opt"]),
            )
        except (KeyError, TypeError, ValueError):
            raise ValueError("grid: expected lists m, T and delta_opt") from None
        for name, values in zip(
            ("m", "T", "delta_opt"), (grid.m_values, grid.t_values, grid.delta_values), strict=True
        ):
            if not values or list(values) != sorted(set(values)):
                raise ValueError(f"grid: {name} values are not distinct and ascending")
        return grid


def _nearest(values: tuple[float, ...], value: float) -> int:
    """Index of the value nearest to ``value`` (the lower one on a tie)."""
    arr = np.asarray(values, dtype=float)
    return int(np.argmin(np.abs(arr - float(value))))
