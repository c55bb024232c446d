"""The compiled part of a scene: bonds, material, loading, and the static options that shape
the compiled program.

A new ``c``, ``beta``, ``rho`` or load value (array leaves) reuses the compiled program.
Options a scene does not use are ``None`` or empty and compile to nothing: no failure test
when ``failure`` is off, no prescribed-motion updates without boundary conditions, no
unbreakable-bond mask when every bond may break, no probes unless asked for.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import numpy as np
import jax.numpy as jnp

from ..model import energy as _energy
from ..model.fused import fused_force
from ..model.material import Material
from .loading import Loading
from .time_functions import RampHold


class Probe(eqx.Module):
    """A saved point or region history.

    Attributes:
        name: series prefix (static).
        kind: ``"point"`` (``u`` and ``v`` of the node nearest a point) or ``"force"``
            (the resultant ``sum V L(u)`` of the internal force on a region, N/m) (static).
        index: node number (point probes), int32; or None.
        mask: ``(N,)`` node mask of the region (force probes), or None.
    """

    name: str = eqx.field(static=True)
    kind: str = eqx.field(static=True)
    index: Any = None
    mask: Any = None


class Model(eqx.Module):
    """Attributes:
        bonds: a bond layout (``PaddedBonds`` or ``StencilBonds``).
        material: ``Material`` (c, beta, rho are differentiable leaves).
        loading: ``Loading`` (values and time-function parameters are leaves).
        failure: whether bonds break irreversibly at ``|S| > k S_c`` (static).
        k: failure threshold factor (static).
        kernel: ``"grad"`` (``-grad PD``) or ``"fused"`` (static).
        crack_origin: x1 of the pre-crack tip on ``x2 = 0`` (the SEN's crack-tip series), m.
        line_tip: compute the SEN's crack tip on the line ``x2 = 0`` at each save (static).
        breakable: bond-shaped mask of the bonds that may fail, or None (all of them).
        initial_velocity: state-shaped ``v(x, 0)``, m/s, or None (rest).
        probes: tuple of ``Probe``.
    """

    bonds: Any
    material: Material
    loading: Loading
    failure: bool = eqx.field(static=True)
    k: float = eqx.field(static=True)
    kernel: str = eqx.field(static=True, default="grad")
    crack_origin: float = eqx.field(static=True, default=0.0)
    line_tip: bool = eqx.field(static=True, default=True)
    breakable: Any = None
    initial_velocity: Any = None
    probes: tuple = ()

    def internal_force(self, u, alive=None, material: Material | None = None):
        """``L(u)`` in the state shape, N/m^3, with the configured kernel."""
        material = material or self.material
        if self.kernel == "fused":
            return fused_force(u, self.bonds, material, alive)
        return _energy.internal_force(u, self.bonds, material, alive)

    def initial_alive(self):
        """Every bond intact, in the form the kernel carries: packed bits
        (``StencilBonds.pack``) for the fused kernel, the boolean mask otherwise; None when
        failure is off."""
        if not self.failure:
            return None
        return self.bonds.pack(self.bonds.valid) if self.kernel == "fused" else self.bonds.valid

    def alive_mask(self, alive):
        """The boolean ``(B, nx, ny)`` mask of a carried ``alive`` (packed or not; None stays None)."""
        if alive is None or alive.dtype == jnp.bool_:
            return alive
        return self.bonds.unpack(alive)

    def carried_alive(self, alive):
        """``alive`` (packed or boolean, e.g. from an older checkpoint) in the carried form."""
        if alive is None or self.kernel != "fused" or alive.dtype != jnp.bool_:
            return alive
        return self.bonds.pack(alive)

    def force_and_failure(self, u, alive, material: Material | None = None):
        """``(L(u), alive')``: the irreversible failure test at ``u`` then the force over the
        surviving bonds (``alive'`` is ``alive`` when failure is off)."""
        material = material or self.material
        if not self.failure:
            return self.internal_force(u, alive, material), alive
        if self.kernel == "fused":
            return fused_force(u, self.bonds, material, alive, k=self.k, breakable=self.breakable)
        S = self.bonds.bond_strain(u)
        alive = _energy.surviving_bonds(S, self.bonds, material, alive, self.k, self.breakable)
        return self.internal_force(u, alive, material), alive

    def ramp_loads(self) -> list:
        """Indices of the body forces that ramp and hold (the paper's load form)."""
        return [i for i, f in enumerate(self.loading.forces) if isinstance(f.time, RampHold)]

    def with_parameters(self, **values) -> "Model":
        """A copy with new ``c``, ``beta``, ``rho``, load values by load name, or, for ramped
        body forces, ``f0`` (the rate of the traction, Pa/s) and ``ramp_time`` (s).  Values
        may be JAX tracers (``pdjax.observe`` differentiates through them); the compiled
        program is reused."""
        mat, load = self.material, self.loading
        dtype = jnp.asarray(mat.c).dtype
        conv = lambda x: jnp.asarray(x, dtype)
        mat = eqx.tree_at(lambda t: (t.c, t.beta, t.rho), mat,
                          tuple(conv(values.pop(k, getattr(mat, k))) for k in ("c", "beta", "rho")))
        f0, ramp = values.pop("f0", None), values.pop("ramp_time", None)
        forces = list(load.forces)
        if f0 is not None or ramp is not None:
            ramps = self.ramp_loads()
            if not ramps:
                raise TypeError("f0 and ramp_time need a scene whose body forces ramp (ramp_hold)")
            for i in ramps:
                old = forces[i]
                t_r = conv(ramp if ramp is not None else old.time.ramp_time)
                rate = f0 if f0 is not None else old.value / old.time.ramp_time
                forces[i] = eqx.tree_at(lambda t: (t.value, t.time.ramp_time), old, (conv(rate * t_r), t_r))
        for name in {f.name for f in forces + list(load.prescribed)} & set(values):
            if np.ndim(values[name]) != 0:  # a vector would broadcast against the grid's last axis
                raise TypeError(f"load {name!r}: a load's value is its magnitude along the load's own "
                                f"direction, a number; got shape {np.shape(values[name])}")
        forces = [eqx.tree_at(lambda t: t.value, f, conv(values.pop(f.name))) if f.name in values else f
                  for f in forces]
        prescribed = [eqx.tree_at(lambda t: t.value, p, conv(values.pop(p.name))) if p.name in values else p
                      for p in load.prescribed]
        if values:
            raise TypeError(f"unknown parameters {sorted(values)}")
        load = type(load)(tuple(forces), tuple(prescribed))
        return eqx.tree_at(lambda t: (t.material, t.loading), self, (mat, load))

    def body_force(self, t):
        """``b(x, t)`` in the state shape, N/m^3."""
        return jnp.zeros(self.bonds.state_shape, jnp.asarray(self.material.c).dtype) + self.loading.body_force(t)
