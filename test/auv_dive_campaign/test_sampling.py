"""Draws: reproducible from the run seed alone, independent streams, right distributions."""
from __future__ import annotations

import numpy as np

from auv_dive_campaign.sampling import coefficient_factor, draw, draw_values, draws, run_seed
from auv_dive_campaign.spec import CoefficientSpread, Distribution, load_campaign


def test_run_seed_is_the_spawned_child() -> None:
    # Independent derivation: the i-th child of SeedSequence(S).spawn(n).
    children = np.random.SeedSequence(1234).spawn(6)
    for i, child in enumerate(children):
        expected = int(child.generate_state(1, np.uint64)[0]) >> 1
        assert run_seed(1234, i) == expected
    assert len({run_seed(1234, i) for i in range(200)}) == 200
    assert all(0 <= run_seed(7, i) < 2**63 for i in range(20))


def test_seed_alone_reproduces_a_draw(synth_campaign) -> None:
    spec = load_campaign(synth_campaign(draws=5))
    d3 = draw(spec, 3)
    again = draw_values(d3.seed, spec.quantities, spec.coefficients)
    assert again == d3.values
    assert [d.values for d in draws(spec)][3] == d3.values
    assert draw(spec, 2).values != d3.values


def test_streams_are_independent_of_other_quantities() -> None:
    q = (('dfz_coefficient', Distribution('uniform', 0.0, 1.0)),
         ('initial_depth', Distribution('normal', 5.0, 1.0)))
    both = draw_values(99, q, CoefficientSpread((('Zww', 0.2),)))
    one = draw_values(99, q[1:], CoefficientSpread())
    assert one['initial_depth'] == both['initial_depth']


def test_distributions_statistics() -> None:
    rng = np.random.default_rng(0)
    u = np.array([coefficient_factor(rng, 0.2, 'uniform') for _ in range(4000)])
    assert u.min() >= 0.8 and u.max() <= 1.2
    # U(0.8, 1.2): mean 1, std 0.4 / sqrt(12) = 0.1155; 4000 samples -> se 0.0018
    np.testing.assert_allclose([u.mean(), u.std()], [1.0, 0.1155], atol=0.008)
    n = np.array([coefficient_factor(rng, 0.1, 'normal') for _ in range(4000)])
    assert n.min() >= 0.8 and n.max() <= 1.2
    # N(1, 0.1) clipped at 2 sigma: var = 1 - 2(1-Phi(2)) - 4 phi(2) + 8 (1-Phi(2)) = 0.9205
    np.testing.assert_allclose([n.mean(), n.std()], [1.0, 0.1 * 0.9594], atol=0.004)
    v = [Distribution('normal', 3.0, 0.5).sample(rng) for _ in range(4000)]
    np.testing.assert_allclose([np.mean(v), np.std(v)], [3.0, 0.5], atol=0.03)
    assert Distribution('fixed', 2.0).sample(rng) == 2.0
