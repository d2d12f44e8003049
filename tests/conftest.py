"""Shared test set-up: JAX's persistent compilation cache (compiles dominate on 2 cores)."""

import os
from pathlib import Path

import jax

import jaxfsi  # noqa: F401  (enables x64 before any test builds arrays)

_cache = Path(os.environ.get("JAXFSI_TEST_CACHE", Path(__file__).resolve().parent.parent / ".jax_cache"))
jax.config.update("jax_compilation_cache_dir", str(_cache))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)

#: Reference data shipped with the package (copies of the project's validation data set).
REFERENCE = Path(jaxfsi.__file__).resolve().parent / "data"
