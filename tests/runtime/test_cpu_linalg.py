"""On the CPU, Cholesky and triangular solves lower to HLO ops, not LAPACK, and agree with numpy."""

import re

import jax
import jax.numpy as jnp
import numpy as np

from lsevo.runtime import cpu_linalg


def _spd(key, batch, n):
    a = jax.random.normal(key, (batch, n, n))
    return a @ jnp.swapaxes(a, -1, -2) + n * jnp.eye(n)


def _factor_solve(a, b):
    factor = jax.scipy.linalg.cho_factor(a)
    return factor[0], jax.scipy.linalg.cho_solve(factor, b)


def test_install_reports_the_rules_found():
    assert cpu_linalg.install() is True


def test_batched_cholesky_solve_calls_no_library_kernel_and_matches_numpy():
    a = _spd(jax.random.key(0), 16, 14)
    b = jax.random.normal(jax.random.key(1), (16, 14))
    fn = jax.jit(jax.vmap(_factor_solve))
    targets = re.findall(r'custom_call_target="([^"]+)"', fn.lower(a, b).compile().as_text())
    assert not [t for t in targets if t.startswith(("lapack", "blas"))], targets
    factor, x = fn(a, b)
    lower = np.linalg.cholesky(np.asarray(a, np.float64))
    upper = np.triu(np.asarray(factor))  # cho_factor's default: upper factor, junk below
    np.testing.assert_allclose(upper, np.swapaxes(lower, -1, -2), rtol=1e-4, atol=1e-4)
    expected = np.linalg.solve(np.asarray(a, np.float64), np.asarray(b, np.float64)[..., None])
    np.testing.assert_allclose(x, expected[..., 0], rtol=1e-4, atol=1e-5)
