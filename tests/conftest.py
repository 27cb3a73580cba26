"""Test-wide settings: JAX on the CPU with lsevo's persistent compilation cache."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

from lsevo.cli import enable_compilation_cache  # noqa: E402

enable_compilation_cache()
