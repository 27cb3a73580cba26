"""CPG structure and dynamics against hand-worked values and closed forms."""

import jax.numpy as jnp
import numpy as np
import pytest

from lsevo.robots import body, suite
from lsevo.sim import cpg


def test_spider_has_8_cpgs_and_10_connections_under_both_rules():
    spider = suite.load("spider")
    for rule in cpg.RULES:
        net = cpg.network(spider, rule)
        assert net.num_hinges == 8
        assert len(net.pairs) == 10
        assert net.num_params == 18


def test_rules_differ_on_directly_chained_hinges():
    # Two hinges in a row sit in neighbouring cells (distance 1); a third is 2 away.
    chain = body.parse("core{front: H[H[H]]}")
    assert cpg.network(chain, "within2").pairs == ((0, 1), (0, 2), (1, 2))
    assert cpg.network(chain, "exactly2").pairs == ((0, 2),)


def test_unknown_rule_is_refused():
    with pytest.raises(ValueError, match="within2"):
        cpg.network(suite.load("spider"), "within3")


def test_system_matrix_layout_hand_worked():
    # Hinges 0 and 1 connected; params -> weights 2p - 1.
    net = cpg.Network(2, ((0, 1),))
    p = jnp.array([0.75, 0.25, 1.0])  # w_xy = 0.5, -0.5; w_x0x1 = 1.0
    m = np.asarray(cpg.system_matrix(cpg.wiring(net), p))
    expected = np.array(
        [
            # dx0 = -w_xy0 y0 - w_x0x1 x1 ; dx1 = -w_xy1 y1 + w_x0x1 x0 ; dy_i = w_xy_i x_i
            [0.0, -1.0, -0.5, 0.0],
            [1.0, 0.0, 0.0, 0.5],
            [0.5, 0.0, 0.0, 0.0],
            [0.0, -0.5, 0.0, 0.0],
        ]
    )
    np.testing.assert_allclose(m, expected)
    np.testing.assert_allclose(m, -m.T)  # the paper's antisymmetry relations


def test_initial_state_is_the_papers_reset():
    s = np.asarray(cpg.initial_state(3))
    np.testing.assert_allclose(s, [-(0.5**0.5)] * 3 + [0.5**0.5] * 3, rtol=1e-6)


@pytest.mark.parametrize("p", [0.9, 0.1, 1.0])
def test_uncoupled_oscillator_is_harmonic_to_rk4_accuracy(p):
    # dx = -a y, dy = a x: z = x + iy obeys z' = i a z, so z(t) = z0 exp(i a t), and one RK4
    # step multiplies z by R = 1 + q + q^2/2 + q^3/6 + q^4/24 with q = i a h.
    a, h, steps = 2 * p - 1, 0.125, 480
    traj = np.asarray(cpg.trajectory(cpg.wiring(cpg.Network(1, ())), jnp.array([p]), steps, h))
    z = traj[:, 0] + 1j * traj[:, 1]
    z0 = complex(-(0.5**0.5), 0.5**0.5)
    k = np.arange(steps)
    q = 1j * a * h
    rk4 = z0 * (1 + q + q**2 / 2 + q**3 / 6 + q**4 / 24) ** k
    np.testing.assert_allclose(z, rk4, atol=2e-5)
    # Global RK4 error after k steps is about k |a h|^5 / 120 (plus float32 rounding).
    exact = z0 * np.exp(1j * a * h * k)
    bound = k * abs(a * h) ** 5 / 120 * 2 + 2e-5
    assert np.all(np.abs(z - exact) <= bound)


def test_zero_weights_hold_the_reset_state():
    net = cpg.network(suite.load("gecko"))
    traj = np.asarray(cpg.trajectory(cpg.wiring(net), jnp.full(net.num_params, 0.5), 10, 0.125))
    np.testing.assert_allclose(traj, np.tile(np.asarray(cpg.initial_state(6)), (10, 1)))


def test_output_is_tanh_of_x():
    s = jnp.array([0.3, -2.0, 5.0, 7.0])
    np.testing.assert_allclose(cpg.output(s), np.tanh([0.3, -2.0]), rtol=1e-6)


def test_padded_wiring_gives_the_same_dynamics():
    # A gecko's network padded to 9 oscillators and 12 pairs, parameters padded with junk.
    net = cpg.network(suite.load("gecko"))
    p = np.random.default_rng(0).uniform(size=net.num_params)
    padded = np.concatenate([p, np.full(8, 0.9)])
    own = np.asarray(cpg.system_matrix(cpg.wiring(net), jnp.asarray(p)))
    big = np.asarray(cpg.system_matrix(cpg.wiring(net, 9, 12), jnp.asarray(padded)))
    n = net.num_hinges
    keep = list(range(n)) + list(range(9, 9 + n))
    np.testing.assert_allclose(big[np.ix_(keep, keep)], own)
    assert np.count_nonzero(big) == np.count_nonzero(own)


def _authors_cpg(weights: np.ndarray, pairs, steps: int, h: float) -> np.ndarray:
    """The authors' DifferentialCPG, written out as their code states it: neurons interleaved
    [A_0, B_0, A_1, B_1, ...], A at +1/sqrt 2 and B at -1/sqrt 2, matrix entries (A_i, B_i) = w_i,
    (B_i, A_i) = -w_i, (A_i, A_j) = w_ij and (A_j, A_i) = -w_ij for i < j, ds/dt = M^T s, one
    classic RK4 step per update; the motor output of each B neuron through the code's sigmoid
    s b (2 / (1 + 2.718^(-2 x / b)) - 1) with s = b = 1. Returns the outputs (steps, n)."""
    n = len(weights) - len(pairs)
    m = np.zeros((2 * n, 2 * n))
    for i in range(n):
        m[2 * i, 2 * i + 1], m[2 * i + 1, 2 * i] = weights[i], -weights[i]
    for k, (i, j) in enumerate(pairs):
        m[2 * i, 2 * j], m[2 * j, 2 * i] = weights[n + k], -weights[n + k]
    f = lambda s: m.T @ s  # noqa: E731
    s = np.tile([np.sqrt(0.5), -np.sqrt(0.5)], n)
    outputs = []
    for _ in range(steps):
        outputs.append(2.0 / (1.0 + 2.718 ** (-2.0 * s[1::2])) - 1.0)
        k1 = f(s)
        k2 = f(s + h / 2 * k1)
        k3 = f(s + h / 2 * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(outputs)


def test_the_b_neuron_output_is_the_authors_code_s_motor_signal():
    # A coupled three-hinge network; the code's weights are 2p - 1 as lsevo's.
    net = cpg.Network(3, ((0, 1), (0, 2)))
    p = np.array([0.9, 0.2, 0.65, 0.3, 0.8])
    states = cpg.trajectory(cpg.wiring(net), jnp.asarray(p), 40, 0.125)
    ours = np.asarray([cpg.output(s, "b") for s in states])
    code = _authors_cpg(2 * p - 1, net.pairs, 40, 0.125)
    # the code's sigmoid base 2.718 (not e) is tanh(0.99989 x): within 2e-4 of lsevo's tanh
    np.testing.assert_allclose(ours, code, atol=2e-4)
    assert np.abs(ours - code).max() > 1e-7  # the base's difference is there, and that small
    # the x neuron drives another signal: the coupled A neuron's, of the opposite sign
    assert np.abs(np.asarray([cpg.output(s, "x") for s in states]) - code).max() > 0.1


def test_output_scale_multiplies_the_signal():
    s = jnp.array([0.3, -1.2, 0.5, 2.0])
    np.testing.assert_allclose(cpg.output(s, "x", 4.0), 4.0 * np.tanh([0.3, -1.2]), rtol=1e-6)
    np.testing.assert_allclose(cpg.output(s, "b", 0.5), 0.5 * np.tanh([-0.5, -2.0]), rtol=1e-6)
