"""XLA:CPU with single-threaded Eigen: its multithreaded Eigen pool can wedge a computation.

On XLA:CPU the intra-op work of some operations (matrix products, reductions) goes to an Eigen
thread pool. Under load that pool has been seen to stop with every thread idle and the
computation never done: the caller waits forever in a host copy (`np.asarray` of the result),
the process sleeping. `--xla_cpu_multi_thread_eigen=false` runs that work on the calling
thread instead; the results are the same values (docs/performance.md measures the cost).

XLA reads XLA_FLAGS when JAX creates its CPU client, on the first use of a device, so `install`
works only before that (entry points call `lsevo.runtime.setup` first). A flag the user sets
in XLA_FLAGS is left as it is.
"""

from __future__ import annotations

import os

FLAG = "--xla_cpu_multi_thread_eigen"


def install() -> None:
    """Add `FLAG`=false to XLA_FLAGS unless XLA_FLAGS names it already (idempotent)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if FLAG not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {FLAG}=false".strip()
