"""Test-wide settings: float32 JAX on the CPU with a persistent compilation cache."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update(
    "jax_compilation_cache_dir",
    os.environ.get("LSEVO_JAX_CACHE", os.path.expanduser("~/.cache/lsevo/jax")),
)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
