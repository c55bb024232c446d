"""JAX's persistent compilation cache for pdjax programs.

``enable_compilation_cache()`` stores every compiled program on disk, so a second run of the
same scene skips XLA's compilation.  The command line turns it on (``pdjax --no-cache ...``
or ``PDJAX_CACHE=off`` turn it off); a library user calls it once, as it changes JAX's
global configuration.  The folder is ``PDJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/pdjax/jax``,
else ``~/.cache/pdjax/jax``.
"""

from __future__ import annotations

import os


def cache_dir() -> str:
    """The folder of the compiled programs."""
    if os.environ.get("PDJAX_CACHE_DIR"):
        return os.environ["PDJAX_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "pdjax", "jax")


def cache_disabled() -> bool:
    """``PDJAX_CACHE`` set to ``off``, ``0``, ``no`` or ``false``."""
    return os.environ.get("PDJAX_CACHE", "").strip().lower() in ("off", "0", "no", "false")


def enable_compilation_cache(path: str | None = None) -> str | None:
    """Turn on JAX's persistent compilation cache in ``path`` (default ``cache_dir()``), for
    every program however quick to compile; returns the folder (None if ``PDJAX_CACHE`` says
    off or the folder cannot be created)."""
    if cache_disabled():
        return None
    import jax

    path = path or cache_dir()
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path
