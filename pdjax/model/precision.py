"""Precision modes.  pdjax never changes JAX's global configuration: float64 work needs the
caller's ``jax.config.update("jax_enable_x64", True)``, and is refused without it instead of
silently running in float32.  A scene that names no precision follows JAX's mode
(``default_precision``): float64 while x64 is on, float32 otherwise."""

from __future__ import annotations

import jax

PRECISIONS = ("float64", "float32")


def default_precision() -> str:
    """The precision of a scene that names none: ``"float64"`` while JAX's x64 mode is on
    (``jax.config.jax_enable_x64``), else ``"float32"``; read when the scene's spec is made."""
    return "float64" if jax.config.jax_enable_x64 else "float32"


def require_x64(precision: str = "float64", what: str = "precision") -> None:
    """Raise ``ValueError`` for float64 work while JAX's x64 mode is off."""
    if precision == "float64" and not jax.config.jax_enable_x64:
        raise ValueError(f"{what}: float64 needs JAX's 64-bit mode, which is off. Call "
                         "jax.config.update('jax_enable_x64', True) at the start of the program "
                         "(import pdjax leaves JAX's configuration alone), or use precision = \"float32\"")
