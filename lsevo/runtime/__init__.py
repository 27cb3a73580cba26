"""Process-wide setup that every entry point calls once (`setup`): XLA:CPU workarounds for MJX
and JAX's persistent compilation cache.

Nothing here runs on import: the command line, `lsevo.learn`, the experiment scripts and the
tests call `setup` (or `install_workarounds` alone, for a library call) before they build a
simulation. Code that builds MJX trials itself on a CPU calls it too.
"""

from __future__ import annotations

import os
from pathlib import Path


def install_workarounds() -> None:
    """The two XLA:CPU fixes MJX needs (idempotent): `tree_barrier` and `cpu_linalg`."""
    from lsevo.runtime import cpu_linalg, tree_barrier

    tree_barrier.install()
    cpu_linalg.install()


def enable_compilation_cache() -> None:
    """Keep compiled rollouts across processes (a resume or a rerun then starts in seconds), in
    LSEVO_JAX_CACHE (default ~/.cache/lsevo/jax)."""
    import jax

    default = Path.home() / ".cache" / "lsevo" / "jax"
    jax.config.update("jax_compilation_cache_dir", os.environ.get("LSEVO_JAX_CACHE", str(default)))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def setup(cache: bool = True) -> None:
    """What an entry point does before simulating: the workarounds, and (`cache`) the
    persistent compilation cache."""
    install_workarounds()
    if cache:
        enable_compilation_cache()
