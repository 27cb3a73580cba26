"""Batched linear algebra on the CPU that cannot hang: jaxlib's LAPACK calls split no batch.

jaxlib 0.10.2 runs a batched LAPACK call (potrf, trsm, syevd) by splitting the batch over
XLA:CPU's thread pool and waiting for the pieces from inside that pool. When as many such calls
run at once as the pool has threads, every thread waits and the program hangs with the CPU
idle. MJX's Newton solver and implicitfast integrator factor a matrix every step, vmapped over
trials, so `lsevo.learn` on 8 random bodies hung on a 2-core machine (gdb: both pool threads in
lapack_spotrf_ffi -> ParallelBatchMap -> BlockingCounter::Wait); CMA-ES (NIPES) takes the
eigendecomposition of every run's covariance, and a tell of several groups of runs hung the
same way in lapack_ssyevd_ffi (docs/performance.md).

`install()` (run by every entry point, `lsevo.runtime.setup`) changes JAX's CPU lowerings:
- cholesky and triangular_solve go to XLA's own HLO ops, which XLA:CPU expands into loops: the
  same factors to rounding, at a cost in speed that `experiments/bench_trial.py --cpu-lapack`
  measures (docs/performance.md);
- eigh keeps LAPACK's syevd / heevd, called on one matrix at a time in a loop over the batch
  (a call on one matrix splits nothing): the same results, bit for bit.
`install(lapack=True)` puts JAX's own rules back, for a jaxlib without the hang. Other
platforms keep their lowerings (cuSOLVER on GPUs). If this JAX no longer has the private rules
used here, nothing changes.
"""

from __future__ import annotations

from functools import partial

from jax import lax
from jax._src.interpreters import mlir
from jax._src.lax import linalg

# primitive, its HLO lowering, JAX's own CPU lowering (LAPACK / BLAS)
_RULES = (
    ("cholesky_p", "_cholesky_lowering", "_cholesky_cpu_lowering"),
    ("triangular_solve_p", "_triangular_solve_lowering", "_triangular_solve_cpu_lower"),
)


_EIGH = ("eigh_p", "_eigh_cpu_gpu_lowering")  # primitive, JAX's CPU (and GPU) rule


def _one_at_a_time(lapack_rule, ctx, operand, **params):
    """A lowering of eigh on the CPU: JAX's own LAPACK rule for one matrix, else a loop over
    the batch (lax.map) that binds eigh to each matrix, which comes back here as one."""
    (aval,) = ctx.avals_in
    if aval.ndim == 2:
        return lapack_rule(ctx, operand, **params, target_name_prefix="cpu")
    primitive = getattr(linalg, _EIGH[0])

    def each(a):
        n = a.shape[-1]
        v, w = lax.map(lambda m: primitive.bind(m, **params), a.reshape(-1, n, n))
        return v.reshape(*a.shape[:-1], v.shape[-1]), w.reshape(*a.shape[:-2], w.shape[-1])

    return mlir.lower_fun(each, multiple_results=True)(ctx, operand)


def install(lapack: bool = False) -> bool:
    """Lower the primitives on the CPU so that no batch is split (or, `lapack`, with JAX's own
    rules again); returns whether this JAX had all the rules. Programs compiled before keep
    their lowering."""
    found = [tuple(getattr(linalg, name, None) for name in names) for names in _RULES]
    eigh = [getattr(linalg, name, None) for name in _EIGH]
    if not all(all(rule is not None for rule in rules) for rules in (*found, eigh)):
        return False
    for primitive, hlo_rule, lapack_rule in found:
        mlir.register_lowering(primitive, lapack_rule if lapack else hlo_rule, platform="cpu")
    primitive, lapack_rule = eigh
    own = partial(lapack_rule, target_name_prefix="cpu")
    mlir.register_lowering(
        primitive, own if lapack else partial(_one_at_a_time, lapack_rule), platform="cpu"
    )
    return True
