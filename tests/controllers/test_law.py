"""The law's algebra exists once per language: numpy `law_step` and C `planquad_law`, bit for bit.

No MuJoCo here: random tables, states and options go through both, and every output
must carry the same bits (compared as integers, so even the sign of a zero counts).
"""

import numpy as np
import pytest

from planquad.controllers.law import ADAPTATION_STATES, INTEGRATOR_STATES, LawParams, law_step
from planquad.vehicle.mixer import mixer

native = pytest.importorskip("planquad.sim.native")


def _native_or_skip():
    from planquad.errors import NativeUnavailable

    try:
        native.load()
    except NativeUnavailable as error:
        pytest.skip(f"no native law here: {error}")


def _bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _random_case(rng, *, integral, adaptive, S):
    """Params, inputs (per-sample states and references: sensor noise makes x_ref per sample)."""
    params = LawParams(mix=mixer(rng.uniform(0.05, 2.0)), integral=integral, adaptive=adaptive,
                       gamma=tuple(rng.uniform(0.01, 40.0, 3)), r=tuple(rng.uniform(0.1, 10.0, 2)),
                       rho_min=0.1, rho_max=10.0, dg_max=0.2)   # z ~ N(0, 0.3): the bound is hit both ways
    m = len(params.state_names)
    z = rng.normal(0.0, 0.3, (m, S))
    if adaptive:
        a = params.adapt_at
        # ρ̂ and σ̂ at, below and above their bounds, so the projection's branches all run.
        z[a] = rng.choice([0.1, 10.0, 0.05, 12.0, 1.0, rng.uniform(0.1, 10.0)], S)
        z[a + 2] = rng.choice([0.1, 10.0, 0.05, 12.0, 1.0, rng.uniform(0.1, 10.0)], S)
    hover = rng.uniform(0.2, 3.0)
    inputs = dict(
        x=rng.normal(0.0, 1.0, (6, S)), z=z,
        x_ref=rng.normal(0.0, 1.0, 6)[:, None] + rng.normal(0.0, 1e-3, (6, S)),   # the noisy reference
        u_ff=np.array([hover, rng.normal(0.0, 0.5)]),
        K=rng.normal(0.0, 5.0, (2, params.n_gain)),
        # Limits that some commands exceed (anti-windup), or none at all.
        low=np.array([0.0, 0.0]) if rng.random() < 0.7 else np.full(2, -np.inf),
        high=np.full(2, rng.uniform(0.3, 2.0)) if rng.random() < 0.7 else np.full(2, np.inf))
    if adaptive:
        inputs.update(dx_ref_dg=rng.normal(0.0, 1.0, 6), du_ff_dg=rng.normal(0.0, 1.0, 2),
                      p_zdot=rng.normal(0.0, 3.0, 6))
    return params, inputs


@pytest.mark.parametrize("integral", [False, True])
@pytest.mark.parametrize("adaptive", [False, True])
def test_numpy_and_c_laws_agree_bit_for_bit(integral, adaptive):
    _native_or_skip()
    rng = np.random.default_rng(1000 + 2 * integral + adaptive)
    S = 64
    saturated_seen = 0
    for _ in range(40):
        params, inputs = _random_case(rng, integral=integral, adaptive=adaptive, S=S)
        u, cmd, zdot = law_step(params, **inputs)
        low, high = inputs["low"], inputs["high"]
        saturated_seen += int(((cmd < low[:, None]) | (cmd > high[:, None])).any(axis=0).sum())
        for i in range(S):
            one = {k: (v[:, i] if k in ("x", "z", "x_ref") else v) for k, v in inputs.items()}
            cu, ccmd, czdot, _ = native.law_once(params, **one)
            np.testing.assert_array_equal(_bits(cu), _bits(u[:, i]))
            np.testing.assert_array_equal(_bits(ccmd), _bits(cmd[:, i]))
            np.testing.assert_array_equal(_bits(czdot), _bits(zdot[:, i]))
    assert saturated_seen > 0     # the anti-windup branch was exercised


def test_states_are_declared_in_a_fixed_order():
    both = LawParams(mix=mixer(1.0), integral=True, adaptive=True)
    assert both.state_names == INTEGRATOR_STATES + ADAPTATION_STATES and both.adapt_at == 2
    np.testing.assert_array_equal(both.initial_states(), [0.0, 0.0, 1.0, 0.0, 1.0])
    assert LawParams(mix=mixer(1.0)).state_names == ()


def test_on_the_reference_without_options_the_command_is_the_mixed_feedforward():
    """A closed form: e = 0 gives u = u_ff and cmd = eq. (6) of it, for any gain."""
    rng = np.random.default_rng(3)
    arm = 0.7
    params = LawParams(mix=mixer(arm))
    x_ref = rng.normal(size=6)
    u_ff = np.array([2.0, 0.3])
    u, cmd, zdot = law_step(params, np.tile(x_ref[:, None], (1, 3)), np.zeros((0, 3)), x_ref=x_ref,
                            u_ff=u_ff, K=rng.normal(size=(2, 6)), low=-np.inf, high=np.inf)
    np.testing.assert_array_equal(u, np.tile(u_ff[:, None], (1, 3)))
    np.testing.assert_allclose(cmd[:, 0], [1.0 + 0.3 / (2 * arm), 1.0 - 0.3 / (2 * arm)], rtol=1e-15)
    assert zdot.shape == (0, 3)


def test_anti_windup_holds_the_integrals_while_a_rotor_saturates():
    params = LawParams(mix=mixer(1.0), integral=True)
    x = np.zeros((6, 2))
    x[0], x[2] = [0.1, 0.1], [-0.2, -0.2]        # e_X = 0.1, e_Z = -0.2
    u, cmd, zdot = law_step(params, x, np.zeros((2, 2)), x_ref=np.zeros(6), u_ff=[1.0, 0.0],
                            K=np.zeros((2, 8)), low=np.array([[0.0, 0.0], [0.0, 0.0]]),
                            high=np.array([[1.0, 0.4], [1.0, 0.4]]))   # sample 2's limit is below 0.5
    np.testing.assert_array_equal(cmd, [[0.5, 0.5], [0.5, 0.5]])
    np.testing.assert_array_equal(zdot, [[0.1, 0.0], [-0.2, 0.0]])
