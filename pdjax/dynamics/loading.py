"""Loads and kinematic boundary conditions, each a fixed spatial profile times ``value h(t)``.

* ``BodyForce``: ``b(x, t) = value h(t) profile(x)`` (N/m^3).  A traction ``T`` (Pa) on an
  edge is the paper's body-force layer: ``b = T / delta`` on the nodes within ``delta`` of
  the edge (``delta = eps`` by default; section 6), so its resultant per unit length is ``T``
  times the loaded length up to the grid's rounding of the layer.
* ``Prescribed``: a velocity (m/s; an impactor) or a displacement (m; a clamp when zero)
  imposed on the components selected by ``mask``: ``value h(t) profile``.  The stepper
  overwrites those components after each update; the reaction they need is what the
  energy balance counts as external power.

``Loading`` holds the tuple of body forces and the tuple of prescribed conditions; a scene
that uses neither kind compiles none of it.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ..model.layout import STATE, field
from .time_functions import TimeFunction


class BodyForce(eqx.Module):
    """Attributes:
        value: magnitude (Pa for a traction layer, whose profile carries ``1/delta``; N/m^3
            for a body force, whose profile is the unit direction).
        time: ``h(t)``.
        profile: state-shaped spatial factor.
        name: the load's name in the deck (static).
    """

    value: jnp.ndarray
    time: TimeFunction
    profile: jnp.ndarray = field(shard=STATE)
    name: str = eqx.field(static=True, default="load")

    def __call__(self, t):
        return self.value * self.time(t) * self.profile


class Prescribed(eqx.Module):
    """Attributes:
        value: magnitude, m/s (``kind="velocity"``) or m (``kind="displacement"``).
        time: ``h(t)``.
        profile: state-shaped direction field (zero outside the region).
        mask: state-shaped bool, the constrained components.
        kind: ``"velocity"`` or ``"displacement"`` (static).
        name: the condition's name in the deck (static).
    """

    value: jnp.ndarray
    time: TimeFunction
    profile: jnp.ndarray = field(shard=STATE)
    mask: jnp.ndarray = field(shard=STATE)
    kind: str = eqx.field(static=True, default="velocity")
    name: str = eqx.field(static=True, default="bc")

    def velocity(self, t):
        h = self.time(t) if self.kind == "velocity" else self.time.rate(t)
        return self.value * h * self.profile

    def displacement(self, t):
        return self.value * self.time(t) * self.profile


class Loading(eqx.Module):
    """Attributes:
        forces: tuple of ``BodyForce``.
        prescribed: tuple of ``Prescribed``.
    """

    forces: tuple = ()
    prescribed: tuple = ()

    def body_force(self, t):
        """``b(x, t)`` in the state shape, N/m^3 (a scalar 0 when there is none)."""
        total = 0.0
        for load in self.forces:
            total = total + load(t)
        return total

    @property
    def constrained(self):
        """State-shaped bool of every prescribed component, or None."""
        if not self.prescribed:
            return None
        out = self.prescribed[0].mask
        for bc in self.prescribed[1:]:
            out = out | bc.mask
        return out

    def impose_velocity(self, v, t):
        """``v`` with every prescribed component set to its value at ``t``."""
        for bc in self.prescribed:
            v = jnp.where(bc.mask, bc.velocity(t), v)
        return v

    def impose_displacement(self, u, t):
        """``u`` with the prescribed displacements set (velocity conditions leave ``u`` free)."""
        for bc in self.prescribed:
            if bc.kind == "displacement":
                u = jnp.where(bc.mask, bc.displacement(t), u)
        return u
