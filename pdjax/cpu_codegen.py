"""XLA's CPU code generation: the SIMD width the command line asks for.

XLA vectorises its CPU loops for 256-bit registers unless told otherwise
(``--xla_cpu_prefer_vector_width``).  On a CPU with AVX-512 the fused kernel runs faster at
512 bits (``python -m benchmarks.kernel`` and ``--vector-width 256``; the figures are in
``benchmarks/README.md``); on a CPU without it the setting changes nothing.  XLA reads the
flag once, when JAX starts its backend, so ``prefer_vector_width`` must come before the first
JAX computation.

Only the command line calls it (``pdjax ...``; ``pdjax --no-vector-width ...`` does not), and
it changes ``XLA_FLAGS`` only when that does something and overrides nobody: not when
``XLA_FLAGS`` names the flag already (the user's value wins), and not once a JAX backend has
started (XLA would not read it again).  ``import pdjax`` changes no global setting: a library
user sets ``XLA_FLAGS`` themselves.
"""

from __future__ import annotations

import os

FLAG = "--xla_cpu_prefer_vector_width"


def flag_value(flags: str) -> str | None:
    """The value ``flags`` (an ``XLA_FLAGS`` string) gives ``FLAG``, the last one if several
    (as XLA reads them); ``""`` for the flag without a value; None when it is absent."""
    value = None
    for token in flags.split():
        name, _, given = token.partition("=")
        if name.lstrip("-") == FLAG.lstrip("-"):
            value = given
    return value


def prefer_vector_width(bits: int = 512) -> bool:
    """Add ``--xla_cpu_prefer_vector_width=bits`` to ``XLA_FLAGS`` unless ``XLA_FLAGS`` names
    that flag already or a JAX backend has started; returns whether ``bits`` is in effect
    (from ``XLA_FLAGS``: what the backend reads when it starts)."""
    flags = os.environ.get("XLA_FLAGS", "")
    given = flag_value(flags)
    if given is not None:
        return given == str(bits)
    from pdjax.parallel.devices import backend_started

    if backend_started():
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {FLAG}={bits}".strip()
    return True
