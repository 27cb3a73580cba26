"""lsevo.runtime.eigen: single-threaded Eigen on XLA:CPU, a flag this jaxlib knows, and a user's
own setting kept."""

import os
import subprocess
import sys

from lsevo.runtime import eigen


def test_the_flag_is_added_once_and_a_users_own_setting_kept(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    eigen.install()
    eigen.install()
    assert os.environ["XLA_FLAGS"] == (
        "--xla_force_host_platform_device_count=2 --xla_cpu_multi_thread_eigen=false"
    )
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=true")
    eigen.install()
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_multi_thread_eigen=true"
    monkeypatch.delenv("XLA_FLAGS")
    eigen.install()
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_multi_thread_eigen=false"


def test_xla_takes_the_flag_and_computes_as_before():
    """XLA aborts on a flag it does not know; with this one a product of matrices is the
    same as numpy's to float32 rounding."""
    code = (
        "from lsevo import runtime; runtime.setup(cache=False); "
        "import os, numpy as np, jax.numpy as jnp; "
        "a = np.arange(64 * 64, dtype=np.float32).reshape(64, 64) / 4096; "
        "error = np.abs(np.asarray(jnp.asarray(a) @ a) - a @ a).max(); "
        "print(os.environ['XLA_FLAGS'], float(error))"
    )
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"} | {"JAX_PLATFORMS": "cpu"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    flags, error = out.stdout.split()
    assert flags == "--xla_cpu_multi_thread_eigen=false" and float(error) < 1e-3
