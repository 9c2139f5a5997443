"""The node group's T-independent Gamma rule (core.scattering.node_rule) against the 1 nm reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.errors import KasumiInputError
from core.scattering import constants as C
from core.scattering.attenuation import gamma_spectral
from core.scattering.cameras import SHIPPED_CAMERAS
from core.scattering.coefficients import beta_mie, beta_rayleigh
from core.scattering.node_rule import (
    NODE_TERMS,
    NODE_TOLERANCE,
    channel_measures,
    node_rule,
    rule_amplitudes,
    rule_gamma,
)

TS = np.linspace(1.0, 20.0, 20)
HS = np.array([C.HEIGHT_MIN_M, 0.0, 400.0, 1500.0, 4000.0, C.HEIGHT_MAX_M])
SS = np.concatenate([[0.0], np.geomspace(1.0, 1e5, 120)])

# Rec.709 -> ACEScg (AP1), D65 -> D60 Bradford, as Blender's OCIO config has it (rounded)
ACESCG = np.array([[0.6131, 0.3395, 0.0474], [0.0702, 0.9164, 0.0134], [0.0206, 0.1096, 0.8698]])


def _worst(rule, camera, matrix=None):
    worst = 0.0
    for T in TS:
        for h in HS:
            ref = gamma_spectral(T, SS, h, camera)
            if matrix is not None:
                ref = ref @ np.asarray(matrix).T
            worst = max(worst, float(np.abs(rule_gamma(rule, T, h, SS) - ref).max()))
    return worst


def test_amplitudes_are_eqs_5_and_6():
    a, b = rule_amplitudes(7.0, 1234.0)
    lam = 550e-9
    x = lam**-2
    assert a * x**2 == pytest.approx(beta_rayleigh(lam, 1234.0), rel=1e-12)
    assert b * x == pytest.approx(beta_mie(lam, 7.0, 1234.0), rel=1e-12)
    assert rule_amplitudes(1.0, 0.0)[1] == 0.0


def test_default_camera_within_tolerance_over_the_whole_domain():
    worst = _worst(node_rule(), "Canon EOS 5D")
    assert worst < 0.5 * NODE_TOLERANCE, worst  # measured 3.0e-5


@pytest.mark.parametrize("camera", sorted(SHIPPED_CAMERAS))
def test_every_shipped_camera_within_tolerance(camera):
    assert _worst(node_rule(camera), camera) < NODE_TOLERANCE


def test_more_terms_converge():
    errs = [_worst(node_rule(n_terms=k), "Canon EOS 5D") for k in (2, 3, 4)]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 1e-5


def test_working_space_rule_is_the_mixed_gamma():
    rule = node_rule("Canon EOS 5D", NODE_TERMS, ACESCG / ACESCG.sum(axis=1, keepdims=True))
    assert _worst(rule, "Canon EOS 5D", ACESCG / ACESCG.sum(axis=1, keepdims=True)) < NODE_TOLERANCE
    # and it differs from the Rec.709 rule by more than the tolerance (the test can fail)
    assert np.abs(rule_gamma(rule, 3.0, 0.0, 5000.0) - rule_gamma(node_rule(), 3.0, 0.0, 5000.0)).max() > 1e-3


def test_negative_primaries_refused():
    bad = np.array([[1.2, -0.2, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(KasumiInputError, match="negative"):
        channel_measures("Canon EOS 5D", bad)


def test_limits():
    rule = node_rule()
    g = rule_gamma(rule, 20.0, C.HEIGHT_MIN_M, np.array([0.0, 1e9]))
    assert np.allclose(g[0], 1.0) and np.all(g[1] == 0.0)
    with pytest.raises(KasumiInputError):
        rule_gamma(rule, 21.0, 0.0, 10.0)
    with pytest.raises(KasumiInputError):
        rule_gamma(rule, 3.0, 9001.0, 10.0)


@settings(max_examples=60, deadline=None)
@given(T=st.floats(1.0, 20.0), h=st.floats(C.HEIGHT_MIN_M, C.HEIGHT_MAX_M), s=st.floats(0.0, 1e5))
def test_random_points_within_tolerance(T, h, s):
    ref = gamma_spectral(T, np.array([s]), h, "Canon EOS 5D")[0]
    assert np.abs(rule_gamma(node_rule(), T, h, np.array([s]))[0] - ref).max() < NODE_TOLERANCE
