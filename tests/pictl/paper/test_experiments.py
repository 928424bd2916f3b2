"""The paper's qualitative claims about learning (Sec 4.1, 4.2, 6.1, 6.3)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import pictl
from pictl import learning as L
from pictl.paper import experiments as P


def test_sec41_anisotropic_noise_sweeps_phi_to_period_four() -> None:
    """m > 0, T = 0: gradient ascent on (c, phi) moves phi from near 0 to pi/2 while c grows."""
    rec = P.sec41_frequency_sweep(m=0.5, c0=0.3, phi0=0.1)
    assert rec.reason == "converged"
    assert np.all(np.diff(rec.phi) >= 0)
    assert rec.phi_final == pytest.approx(np.pi / 2, abs=1e-4)
    assert rec.c_final > rec.c[0] and rec.c[5] > rec.c[0]
    assert rec.pi[-1] > rec.pi[0]
    json.dumps(rec.to_dict())


def test_sec41_isotropic_noise_leaves_phi_alone() -> None:
    rec = P.sec41_frequency_sweep(m=0.0, c0=0.3, phi0=0.1)
    assert np.max(np.abs(rec.phi - 0.1)) < 1e-12
    assert rec.c_final == pytest.approx(np.sqrt(1 - 2 * 0.3), abs=1e-6)  # Tr Sigma = Tr D / (1 - c^2)


@pytest.mark.parametrize("m", [0.0, 0.5])
def test_sec41_without_penalty_c_runs_to_the_stability_boundary(m: float) -> None:
    rec = P.sec41_frequency_sweep(m=m, lam=0.0, eps=0.002, c0=0.3, phi0=0.1, record_every=1)
    assert rec.reason in ("c_max", "diverged")
    assert np.all(np.diff(rec.c) > 0) and rec.c_final > 0.9
    if m == 0.0:
        assert np.max(np.abs(rec.phi - 0.1)) < 1e-12
    else:
        assert rec.phi_final > 0.1 + 0.02 and np.all(np.diff(rec.phi) >= 0)


def test_sec63_resonance_variants() -> None:
    """T = w U(omega): c fixed -> phi = omega; Eq. 29 stops short; Eq. 32 with large lambda and
    normalisation reach omega; Eq. 32 with small lambda diverges."""
    rec = P.sec63_resonance(w=0.5, omega=1.0, phi0=0.0)
    p = rec.paths
    assert p["fixed_gain"].converged and rec.gap("fixed_gain") < 1e-6
    sp = p["state_power"]
    assert sp.converged and 0.2 < sp.phi_final < 1.0 - 0.2  # moved towards omega, stopped well short
    mu = sp.c[-1] ** 2 + 0.25 + 2 * sp.c[-1] * 0.5 * np.cos(sp.phi_final - 1.0)
    assert mu == pytest.approx(1 - 0.002 / 0.01, abs=1e-8)  # the stationarity condition of Sec 6.3
    assert p["weight_decay"].converged and rec.gap("weight_decay") < 1e-6
    assert p["weight_decay_small"].reason == "diverged"
    assert p["normalized"].converged and rec.gap("normalized") < 1e-6
    assert np.allclose(p["normalized"].c, 0.3)
    json.dumps(rec.to_dict())


def test_sec63_online_self_referential_loop() -> None:
    """Stochastic Eq. 30 with normalisation and an RLS world model: the ensemble locks onto omega."""
    rec = P.sec63_resonance(online=True, online_steps=3000, ensemble=10, steps=10)
    on = rec.paths["normalized_online"]
    assert on.reason == "steps"
    assert on.phi_final == pytest.approx(1.0, abs=0.05)
    assert on.phi[0] == pytest.approx(0.0)


@pytest.mark.parametrize("n", [2, 5])
def test_sec6_learning_record(n: int) -> None:
    rec = P.sec6_learning(n=n, eps=0.01, lam=0.002)
    assert rec.gamma == pytest.approx(0.8)
    assert rec.pi_predicted == pytest.approx(0.5 * n * np.log(5.0))
    assert rec.pi_final == pytest.approx(rec.pi_predicted, abs=1e-8)
    np.testing.assert_allclose(rec.rrt_eigenvalues, 0.8, atol=1e-9)
    assert rec.orthogonality_defect < 1e-8 and rec.converged
    assert rec.verdict.stationary and rec.verdict.kind == "maximum"
    d = rec.to_dict()
    json.dumps(d)
    assert d["pi_predicted"] == pytest.approx(rec.pi_predicted)


def test_sec6_learning_online() -> None:
    """The robot learns T and V by RLS while Eq. 29 runs on its model: it ends near the same fixed point."""
    rec = P.sec6_learning(n=2, mode="online", steps=5000)
    assert rec.mode == "online" and rec.converged
    assert rec.pi_final == pytest.approx(rec.pi_predicted, abs=0.1)
    np.testing.assert_allclose(rec.rrt_eigenvalues, 0.8, atol=0.05)


def test_experiment_arguments_raise_pictl_errors() -> None:
    for bad in ("3", None, 1 + 2j, [1], {}, 10**400):
        with pytest.raises(pictl.PictlError, match="c0|phi0"):
            P.sec41_frequency_sweep(c0=bad, steps=5)
        with pytest.raises(pictl.PictlError, match="w must"):
            P.sec63_resonance(w=bad, steps=5)
        with pytest.raises(pictl.PictlError, match="c0"):
            P.sec63_resonance(c0=bad, steps=5)
    with pytest.raises(pictl.PictlError, match="would need"):
        P.sec6_learning(n=10**6, steps=5)
    for bad in ("x", -1):
        with pytest.raises(pictl.PictlError, match="seed"):
            P.sec6_learning(seed=bad, steps=5)
    rec = P.sec63_resonance(steps=20)
    with pytest.raises(pictl.PictlError, match="name must be one of the variants"):
        rec.gap("x")


def test_the_paper_package_holds_the_experiments() -> None:
    assert pictl.cases is pictl.paper.cases
    assert P.sec6_learning is pictl.paper.experiments.sec6_learning
    with pytest.raises(AttributeError):
        L.sec6_learning  # noqa: B018 - the experiments live in pictl.paper only


def test_rotation_part_checks_the_shape() -> None:
    from pictl.paper.experiments import rotation_part

    for bad in (0.5, np.zeros((3, 3))):
        with pytest.raises(pictl.ShapeError, match=r"C must be a 2 x 2 controller or a stack \(\.\.\., 2, 2\)"):
            rotation_part(bad)
    c, phi = rotation_part(0.3 * pictl.rotation(0.4))
    assert c == pytest.approx(0.3, rel=1e-15) and phi == pytest.approx(0.4, rel=1e-15)
    assert np.isnan(rotation_part(np.full((2, 2), np.nan))[0])  # a diverged run's record stays NaN


def test_sec6_mode_must_be_a_name() -> None:
    from pictl.paper.experiments import sec6_learning

    with pytest.raises(pictl.InvalidParameterError, match="mode must be 'expected' or 'online'"):
        sec6_learning(mode=np.array(["a", "b"]))  # type: ignore[arg-type]
