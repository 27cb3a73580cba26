"""The paper's CPG network: one (x, y) oscillator per hinge, couplings between neighbours.

dx_i/dt = w_yx,i y_i + sum_j w_xjxi x_j,  dy_i/dt = w_xy,i x_i,  with w_yx,i = -w_xy,i and
w_xjxi = -w_xixj. The whole network is the linear system ds/dt = M s over s = (x, y), where
M is antisymmetric. Parameter layout (length n_hinges + n_connections, each p in [0, 1],
weight 2p - 1): first w_xy,i per hinge in the body's hinge order, then w_xixj per connection
(i < j, sorted). One classic RK4 step per control period; motor output tanh(x_i) (or the
authors' code's B neuron, scaled: `output`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lsevo.robots.body import Module, hinge_paths, layout
from lsevo.sim.config import DEFAULT_RULE, RULES, OutputNeuron, Rule


class Network(NamedTuple):
    """Static structure of a CPG network: hinge count and connected hinge pairs (i < j)."""

    num_hinges: int
    pairs: tuple[tuple[int, int], ...]

    @property
    def num_params(self) -> int:
        return self.num_hinges + len(self.pairs)


def network(body: Module, rule: Rule = DEFAULT_RULE) -> Network:
    """Connect hinges at grid Manhattan distance <= 2 (paper) or exactly 2 (authors' code)."""
    if rule not in RULES:
        raise ValueError(f"unknown neighbour rule {rule!r}; choose one of {', '.join(RULES)}")
    cells = layout(body)
    hinges = [cells[p] for p in hinge_paths(body)]
    pairs = []
    for i, (xi, yi) in enumerate(hinges):
        for j in range(i + 1, len(hinges)):
            dist = abs(xi - hinges[j][0]) + abs(yi - hinges[j][1])
            if dist == 2 or (rule == "within2" and dist < 2):
                pairs.append((i, j))
    return Network(len(hinges), tuple(pairs))


class Wiring(NamedTuple):
    """A network as index arrays into a parameter vector: paddable, so robots can be stacked.

    Padded hinges and pairs have mask False and contribute nothing (their weights are 0).
    """

    hinge_param: jax.Array  # (n,) int: index of hinge i's w_xy in the parameter vector
    hinge_mask: jax.Array  # (n,) bool
    pair_i: jax.Array  # (m,) int
    pair_j: jax.Array  # (m,) int
    pair_param: jax.Array  # (m,) int: index of the pair's w_xixj
    pair_mask: jax.Array  # (m,) bool


def wiring(net: Network, max_hinges: int | None = None, max_pairs: int | None = None) -> Wiring:
    """Index arrays of `net`, padded to `max_hinges` oscillators and `max_pairs` connections."""
    n, m = net.num_hinges, len(net.pairs)
    max_hinges, max_pairs = max_hinges or n, max_pairs if max_pairs is not None else m
    if max_hinges < n or max_pairs < m:
        raise ValueError(
            f"cannot pad a network of {n} hinges, {m} pairs to {max_hinges}, {max_pairs}"
        )
    pairs = np.zeros((max_pairs, 2), np.int32)
    pairs[:m] = np.array(net.pairs, np.int32).reshape(m, 2)
    pad = np.arange(max_pairs) < m
    return Wiring(
        hinge_param=jnp.asarray(np.where(np.arange(max_hinges) < n, np.arange(max_hinges), 0)),
        hinge_mask=jnp.asarray(np.arange(max_hinges) < n),
        pair_i=jnp.asarray(pairs[:, 0]),
        pair_j=jnp.asarray(pairs[:, 1]),
        pair_param=jnp.asarray(np.where(pad, n + np.arange(max_pairs), 0).astype(np.int32)),
        pair_mask=jnp.asarray(pad),
    )


def system_matrix(w: Wiring, params: jax.Array) -> jax.Array:
    """M (2n x 2n) of ds/dt = M s from a parameter vector in [0, 1]^d."""
    weights = 2.0 * params - 1.0
    w_xy = jnp.where(w.hinge_mask, weights[w.hinge_param], 0.0)
    w_pair = jnp.where(w.pair_mask, weights[w.pair_param], 0.0)
    n = w.hinge_mask.shape[0]
    # Row: receiving oscillator. x_i drives x_j with w_xixj; x_j drives x_i with -w_xixj.
    coupling = jnp.zeros((n, n), weights.dtype)
    coupling = coupling.at[w.pair_j, w.pair_i].add(w_pair).at[w.pair_i, w.pair_j].add(-w_pair)
    diag = jnp.diag(w_xy)
    return jnp.block([[coupling, -diag], [diag, jnp.zeros((n, n), weights.dtype)]])


def initial_state(num_hinges: int, dtype=jnp.float32) -> jax.Array:
    """The paper's reset: every oscillator at (x, y) = (-1/sqrt 2, +1/sqrt 2)."""
    half = np.sqrt(0.5)
    return jnp.concatenate([jnp.full(num_hinges, -half, dtype), jnp.full(num_hinges, half, dtype)])


def rk4_step(m: jax.Array, s: jax.Array, h: float) -> jax.Array:
    """One classic Runge-Kutta 4 step of ds/dt = M s."""
    k1 = m @ s
    k2 = m @ (s + 0.5 * h * k1)
    k3 = m @ (s + 0.5 * h * k2)
    k4 = m @ (s + h * k3)
    return s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def output(s: jax.Array, neuron: OutputNeuron = "x", scale: float = 1.0) -> jax.Array:
    """Motor commands scale * tanh(activity), in [-scale, scale]: the activity of the x neurons
    (the paper's equations), or of the authors' code's B neurons ("b"). That code couples its
    A neurons and starts from (A, B) = (+1/sqrt 2, -1/sqrt 2): the same linear system as
    lsevo's from the opposite state, so A = -x and B = -y at every step."""
    n = s.shape[0] // 2
    activity = s[:n] if neuron == "x" else -s[n:]
    return scale * jnp.tanh(activity)


def trajectory(w: Wiring, params: jax.Array, steps: int, h: float) -> jax.Array:
    """States at the start of each of `steps` control periods, shape (steps, 2n), via lax.scan."""
    m = system_matrix(w, params)

    def step(s, _):
        return rk4_step(m, s, h), s

    init = initial_state(w.hinge_mask.shape[0], params.dtype)
    return jax.lax.scan(step, init, None, length=steps)[1]
