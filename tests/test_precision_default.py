"""A scene's precision follows JAX's x64 mode unless it is named; the bundled decks name float64.

The x64 checks run in fresh interpreters, so the test session's own x64 setting (conftest
turns it on) does not matter."""

import os
import subprocess
import sys
import tomllib

import pytest

from pdjax.scenes.deck import bundled, read_deck

DECK = """
name = "tiny"
horizon = 4e-3
m = 4
[body]
width = 0.04
height = 0.04
[material]
E = 72e9
Gc = 3.8
rho = 2440.0
[run]
t_end = 2e-6
save_every = 1e-6
"""

CHECK = """
import jax, pytest
{setup}
import pdjax
from pdjax.scenes.deck import parse_deck
assert jax.config.jax_enable_x64 == {x64}
s = pdjax.sen(horizon=0.01)
assert str(s.material.c.dtype) == {expected!r}, s.material.c.dtype
assert s.meta["precision"] == {expected!r}
spec = parse_deck({deck!r})
assert spec.precision == {expected!r}, spec.precision
assert str(pdjax.build(spec).material.c.dtype) == {expected!r}
assert pdjax.sen(horizon=0.01, precision="float32").meta["precision"] == "float32"
if {x64}:
    assert pdjax.sen(horizon=0.01, precision="float64").meta["precision"] == "float64"
else:
    with pytest.raises(ValueError, match="jax_enable_x64"):
        pdjax.sen(horizon=0.01, precision="float64")
    deck64 = {deck!r}.replace("m = 4", 'm = 4\\nprecision = "float64"')
    assert parse_deck(deck64).precision == "float64"
    with pytest.raises(ValueError, match="jax_enable_x64"):
        pdjax.build(parse_deck(deck64))
assert jax.config.jax_enable_x64 == {x64}   # pdjax changed nothing
"""


@pytest.mark.parametrize("x64, expected", [(False, "float32"), (True, "float64")])
def test_default_precision_follows_jax_x64_mode(x64, expected):
    """``pdjax.sen()`` and a deck without ``precision`` build float32 with x64 off and float64
    with it on; an explicit float64 without x64 is refused, naming ``jax_enable_x64``."""
    setup = 'jax.config.update("jax_enable_x64", True)' if x64 else ""
    code = CHECK.format(setup=setup, x64=x64, expected=expected, deck=DECK)
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


@pytest.mark.parametrize("name", sorted(bundled()))
def test_bundled_decks_name_float64(name):
    """Each bundled deck says ``precision = "float64"`` itself (its results do not depend on
    the caller's x64 mode; the command line turns x64 on for it)."""
    path = bundled()[name]
    with open(path, "rb") as f:
        assert tomllib.load(f)["precision"] == "float64"
    assert read_deck(name).precision == "float64"
