"""The node group's exponential sums (core/scattering/mixture.py) against Eq. 3."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.scattering import mixture

S = np.unique(np.concatenate([np.linspace(0.0, 100_000.0, 4001), np.geomspace(0.1, 1e5, 200)]))


def _sum(w, r, s):
    return np.stack([np.exp(-np.multiply.outer(s, r[c])) @ w[c] for c in range(3)], axis=-1)


def test_gauss_rule_is_exact_for_few_points():
    w, x = mixture.gauss_rule([3e-5, 1e-5, 2e-5], [0.2, 0.5, 0.3], 3)
    assert np.allclose(np.sort(x), [1e-5, 2e-5, 3e-5], rtol=1e-10)
    assert np.allclose(w[np.argsort(x)], [0.5, 0.3, 0.2], rtol=1e-10)


def test_gauss_rule_matches_moments():
    rng = np.random.default_rng(1)
    x = rng.uniform(1.0, 5.0, 200)
    p = rng.uniform(0.0, 1.0, 200)
    w, r = mixture.gauss_rule(x, p, 3)
    for k in range(6):  # an n-point Gauss rule integrates degree <= 2n-1 exactly
        assert np.sum(w * r**k) == pytest.approx(np.sum(p * x**k), rel=1e-9)


@pytest.mark.parametrize("n_terms, bound", [(3, 1e-4), (4, 2e-5)])
@pytest.mark.parametrize("turbidity", [1.0, 1.7, 2.1, 4.36, 10.0, 20.0])
@pytest.mark.parametrize("height_m", [0.0, 40.0, 3000.0])
def test_gauss_sums_match_the_spectral_integral(turbidity, height_m, n_terms, bound):
    from core.scattering import beta_total, gamma_spectral, spectral_weights

    lam, wq = spectral_weights()
    w, r = mixture.exponential_sum(beta_total(lam * 1e-9, turbidity, height_m), wq, n_terms)
    assert w.shape == r.shape == (3, n_terms)
    assert np.allclose(w.sum(axis=1), 1.0, atol=1e-12)  # Gamma(0) = 1
    ref = gamma_spectral(turbidity, S, height_m)
    assert np.abs(_sum(w, r, S) - ref).max() <= bound


@settings(max_examples=25, deadline=None)
@given(st.floats(1.0, 20.0), st.floats(0.0, 3000.0))
def test_sums_are_valid_attenuations(turbidity, height_m):
    from core.scattering import beta_total, spectral_weights

    lam, wq = spectral_weights()
    beta = beta_total(lam * 1e-9, turbidity, height_m)
    w, r = mixture.exponential_sum(beta, wq, 4)
    assert np.all(w >= 0) and np.all(r >= beta.min() * (1 - 1e-9)) and np.all(r <= beta.max() * (1 + 1e-9))
    g = _sum(w, r, S)
    assert np.all(np.diff(g, axis=0) <= 1e-15)  # decreasing in s
    assert np.all((g >= 0) & (g <= 1 + 1e-12))


def test_gauss_mixture_is_the_node_groups_sum():
    from core.scattering import beta_total, spectral_weights

    lam, wq = spectral_weights()
    want = mixture.exponential_sum(beta_total(lam * 1e-9, 4.36, 40.0), wq, 4)
    got = mixture.gauss_mixture(4.36, 40.0, n_terms=4)
    np.testing.assert_allclose(got[0], want[0])
    np.testing.assert_allclose(got[1], want[1])
