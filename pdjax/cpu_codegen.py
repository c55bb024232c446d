"""XLA's CPU code generation: the SIMD width the command line asks for.

XLA vectorises its CPU loops for 256-bit registers unless told otherwise
(``--xla_cpu_prefer_vector_width``).  On a CPU with AVX-512 the fused kernel runs faster at
512 bits (``python -m benchmarks.kernel`` and ``--vector-width 256``; the figures are in
``benchmarks/README.md``); on a CPU without it the setting changes nothing.  XLA reads the
flag once, when JAX starts its backend, so ``prefer_vector_width`` must come before the first
JAX computation.  The command line calls it; a library user sets ``XLA_FLAGS`` themselves,
as ``import pdjax`` changes no global setting.
"""

from __future__ import annotations

import os

FLAG = "--xla_cpu_prefer_vector_width"


def prefer_vector_width(bits: int = 512) -> bool:
    """Add ``--xla_cpu_prefer_vector_width=bits`` to ``XLA_FLAGS`` unless it is there
    already or JAX's backend has started; returns whether the setting is in effect."""
    flags = os.environ.get("XLA_FLAGS", "")
    if FLAG in flags:
        return f"{FLAG}={bits}" in flags
    from jax._src import xla_bridge

    if xla_bridge.backends_are_initialized():
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {FLAG}={bits}".strip()
    return True
