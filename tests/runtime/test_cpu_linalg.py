"""On the CPU, Cholesky and triangular solves lower to HLO ops, not LAPACK, and agree with numpy;
eigh calls LAPACK one matrix at a time, with its batched results bit for bit, and side-by-side
batched calls that hang with jaxlib's own rule run through."""

import re
import subprocess
import sys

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


def _eigh_targets(fn, *args) -> list[tuple[str, str]]:
    """(target, shape of the vectors it gives) of every LAPACK eigendecomposition in fn's
    compiled program."""
    text = fn.lower(*args).compile().as_text()
    calls = re.findall(r'= \((\w+\[[\d,]*\])[^\n]*custom_call_target="(lapack_\w+evd\w*)"', text)
    return [(target, shape) for shape, target in calls]


def test_batched_eigh_is_lapack_s_one_matrix_at_a_time_bit_for_bit():
    a = _spd(jax.random.key(2), 12, 9).reshape(3, 4, 9, 9)
    try:
        cpu_linalg.install(lapack=True)
        batched = jax.jit(jnp.linalg.eigh)
        assert _eigh_targets(batched, a) == [("lapack_ssyevd_ffi", "f32[3,4,9,9]")]
        w0, v0 = batched(a)
    finally:
        cpu_linalg.install()
    each = jax.jit(lambda m: jnp.linalg.eigh(m))  # a new program: lowered with the loop
    assert _eigh_targets(each, a) == [("lapack_ssyevd_ffi", "f32[9,9]")]
    w, v = each(a)
    np.testing.assert_array_equal(w, w0)
    np.testing.assert_array_equal(v, v0)
    np.testing.assert_allclose(w, np.linalg.eigvalsh(np.asarray(a, np.float64)), rtol=1e-4)


HANG = """
import jax, jax.numpy as jnp, numpy as np
from lsevo.runtime import cpu_linalg
cpu_linalg.install()
rng = np.random.default_rng(0)
ms = [m @ m.transpose(0, 2, 1) for m in rng.normal(size=(12, 5, 30, 30)).astype(np.float32)]
@jax.jit
def f(*ms):  # twelve batched eigendecompositions that XLA may run side by side
    def body(i, total):
        return total + sum(jnp.linalg.eigh(m + i)[1].sum() for m in ms)
    return jax.lax.fori_loop(0, 3, body, 0.0), [jnp.linalg.eigh(m)[0] for m in ms]
for _ in range(20):
    jax.block_until_ready(f(*ms))
print("through")
"""


def test_side_by_side_batched_eighs_run_through():
    # with jaxlib's own rule this program hangs on a 2-core machine at its first call, every
    # pool thread in lapack_ssyevd_ffi -> ParallelBatchMap -> BlockingCounter::Wait
    done = subprocess.run([sys.executable, "-c", HANG], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "through", done.stderr[-2000:]
