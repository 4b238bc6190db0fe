"""One standardizer for every learned component: per-column mean and standard deviation, numpy or torch.

The transition model and classifier fold it into their first and last layers (models/nets.py ``fold``); the
GP critics normalize their inputs with it before the neighbour search and the kernel. Columns with no spread
(at most ``floor``, e.g. a constant step count) get a scale of 1, which keeps them finite and distance-neutral.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

# The networks' convention (torch's sample standard deviation, a 1e-8 floor): every cached model was fitted
# with it, so it stays theirs; the critics use the population standard deviation and a 1e-12 floor.
NETWORK_FIT = {"ddof": 1, "floor": 1e-8}


@dataclass(frozen=True, eq=False)
class Standardizer:
    """``(x - mean) / std`` per column.

    Attributes:
        mean: (D,) column means (a numpy array or a torch tensor, as fitted).
        std: (D,) column standard deviations, 1 where a column's spread is at most the fit's floor.
    """

    mean: Any
    std: Any

    @classmethod
    def fit(cls, x, ddof: int = 0, floor: float = 1e-12) -> Standardizer:
        """Fit on (N, D) rows: a torch tensor gives torch statistics, anything else float64 numpy ones."""
        if isinstance(x, torch.Tensor):
            std = x.std(dim=0, correction=ddof)
            return cls(x.mean(dim=0), torch.where(std > floor, std, torch.ones_like(std)))
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or len(x) == 0:
            raise ValueError(f"a Standardizer is fitted on (N, D) rows with N >= 1, got shape {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("cannot fit a Standardizer on rows with NaN or inf")
        std = x.std(axis=0, ddof=ddof)
        return cls(x.mean(axis=0), np.where(std > floor, std, 1.0))

    @property
    def dim(self) -> int:
        """The input dimension D."""
        return int(self.mean.shape[0])

    def apply(self, x):
        """Standardized ``x`` (..., D): a torch tensor stays one; anything else becomes float64 numpy."""
        if isinstance(x, torch.Tensor):
            return (x - self.mean) / self.std
        return (np.asarray(x, dtype=np.float64) - self.mean) / self.std
