"""
Drawing the uncertain plants of a campaign, reproducibly.

Draw ``i`` of a campaign with seed ``S`` gets the 63-bit run seed
``SeedSequence(S, spawn_key=(i,))`` (the i-th child of ``SeedSequence(S)``). Every drawn
value comes from its own stream ``SeedSequence([run_seed, crc32(name)])``, so the run
seed alone reproduces the whole draw, and adding or removing one uncertain quantity
does not change the values drawn for the others. The same seed also seeds the
simulator's sensor noise, and every controller sees the same draw (paired comparison).
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from .spec import CampaignSpec, CoefficientSpread, Distribution


@dataclass(frozen=True)
class Draw:
    """
    One drawn plant: its index in the campaign, its run seed and the drawn values.

    ``values`` maps a quantity name (see `spec.QUANTITIES`, in its unit) or
    ``coef.<name>`` (a dimensionless factor on the nominal coefficient) to a float.
    """

    index: int
    seed: int
    values: dict[str, float]


def run_seed(campaign_seed: int, index: int) -> int:
    """Return the 63-bit seed of draw ``index`` (non-negative, fits an int64 column)."""
    ss = np.random.SeedSequence(campaign_seed, spawn_key=(index,))
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def _stream(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(name.encode())]))


def coefficient_factor(rng: np.random.Generator, spread: float, distribution: str) -> float:
    """Factor on a nominal coefficient: U[1-s, 1+s] or N(1, s) clipped to 1 +- 2 s."""
    if distribution == 'uniform':
        return float(rng.uniform(1.0 - spread, 1.0 + spread))
    return float(np.clip(rng.normal(1.0, spread), 1.0 - 2.0 * spread, 1.0 + 2.0 * spread))


def draw_values(seed: int, quantities: Iterable[tuple[str, Distribution]],
                coefficients: CoefficientSpread) -> dict[str, float]:
    """Draw every uncertain value for one run seed."""
    values = {name: dist.sample(_stream(seed, name)) for name, dist in quantities}
    for name, spread in coefficients.spreads:
        key = f'coef.{name}'
        values[key] = coefficient_factor(_stream(seed, key), spread, coefficients.distribution)
    return values


def draw(spec: CampaignSpec, index: int) -> Draw:
    """Return draw ``index`` of a campaign."""
    seed = run_seed(spec.seed, index)
    return Draw(index, seed, draw_values(seed, spec.quantities, spec.coefficients))


def draws(spec: CampaignSpec) -> list[Draw]:
    """Return every draw of a campaign, in index order."""
    return [draw(spec, i) for i in range(spec.draws)]
