"""No stale answers: the calibration returns what its computation gives for exactly the inputs
asked, however close another input it has seen.

The calibration keeps no cache of its own (each docstring says what a cache would save); the
one table it reads, ``fit._TABLE`` of common lattices, is keyed on the exact ``m``.  A cache
or table keyed on a rounded number would hand one input's answer to another that rounds alike.
So each test asks for two inputs one float apart (``np.nextafter``) whose fresh answers differ,
and checks that the answers given equal the fresh ones bit for bit (the same float64 arithmetic
on the same inputs), asked in either order and twice.
"""

import numpy as np

from pdjax.calibration import fit as calibration
from pdjax.calibration import virtual_tests as vt


def up(x: float) -> float:
    """The next float above ``x``: the smallest change an input can make."""
    return float(np.nextafter(x, np.inf))


E, GC = calibration._REFERENCE


def fresh(m, k, influence="normalized"):
    """``calibrated_constants``' answer for ``(E, GC)`` from a new ``calibrate``, the same
    scaling in the same order."""
    fit = calibration.calibrate(E, GC, 1e-3, m, influence, k)
    cu, bu = fit.c / GC, fit.beta * GC / E
    return cu * GC, bu * E / GC


def test_calibrated_constants_tell_inputs_one_float_apart():
    """With a failure factor the fit is computed: ``m`` one float up, or ``k`` one float up,
    moves the fitted constants in their last bits, and each call returns its own fit."""
    m, k = 4.0, 1.0
    inputs = [(m, k), (up(m), k), (m, up(k))]
    expected = [fresh(*x) for x in inputs]
    assert len(set(expected)) == 3  # the three are told apart: a rounded key would fail below
    for order in (inputs, inputs[::-1]):
        for mi, ki in order:
            assert calibration.calibrated_constants(E, GC, 1e-3, mi, failure_k=ki) == expected[inputs.index((mi, ki))]


def test_the_table_serves_its_own_m_only():
    """Without failure, ``m = 4`` reads the table; ``m`` one float below 4 is not in it and
    gets its own fit (a table looked up by a rounded ``m`` would return the entry for 4).  One
    float above 4 the fit happens to land on the table's numbers (measured), so below it is."""
    cu, bu = calibration._TABLE[(4.0, "normalized")]
    table = (cu * GC, bu * E / GC)
    below = float(np.nextafter(4.0, -np.inf))
    moved = fresh(below, None)
    assert moved != table
    for _ in range(2):
        assert calibration.calibrated_constants(E, GC, 1e-3, 4.0) == table
        assert calibration.calibrated_constants(E, GC, 1e-3, below) == moved


def test_lattice_stencil_is_its_own_per_call():
    """A caller that changes the stencil it got (an array in place, the dict) changes nothing
    another call returns; and a horizon one float up moves the grid spacing and weights."""
    mine = vt.lattice_stencil(1e-3, 4.0)
    kept = {k: np.copy(v) for k, v in mine.items()}
    mine["weight"][:] = 0.0
    del mine["r"]
    again = vt.lattice_stencil(1e-3, 4.0)
    assert again.keys() == kept.keys()
    for k in kept:
        np.testing.assert_array_equal(again[k], kept[k])
    moved = vt.lattice_stencil(up(1e-3), 4.0)
    assert moved["h"] != kept["h"] and not np.array_equal(moved["weight"], kept["weight"])
