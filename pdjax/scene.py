"""Scenes: what the user builds (``Scene``) and the pure part that is compiled (``Model``).

``Model`` holds the bonds, the material, the loading and the static options that shape the
compiled program.  A new ``c``, ``beta``, ``rho`` or load (array leaves) reuses the compiled
program.  ``Scene`` adds the descriptive metadata (horizon, preset, sizes) and the node-array
API; it never enters a jitted function itself, so changing its metadata costs no compile.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from . import energy as _energy
from .fused import fused_force
from .loading import Loading
from .material import Material


class Model(eqx.Module):
    """Attributes:
        bonds: a bond layout (``PaddedBonds`` or ``StencilBonds``).
        material: ``Material`` (c, beta, rho are differentiable leaves).
        loading: ``Loading`` (f0, ramp_time are leaves).
        failure: whether bonds break irreversibly at ``|S| > k S_c`` (static).
        k: failure threshold factor (static).
        kernel: ``"grad"`` (``-grad PD``) or ``"fused"`` (static).
        crack_origin: x1 of the pre-crack tip, the crack tip before any softening, m.
    """

    bonds: Any
    material: Material
    loading: Loading
    failure: bool = eqx.field(static=True)
    k: float = eqx.field(static=True)
    kernel: str = eqx.field(static=True, default="grad")
    crack_origin: float = eqx.field(static=True, default=0.0)

    def internal_force(self, u, alive=None, material: Material | None = None):
        """``L(u)`` in the state shape, N/m^3, with the configured kernel."""
        material = material or self.material
        if self.kernel == "fused":
            return fused_force(u, self.bonds, material, alive)
        return _energy.internal_force(u, self.bonds, material, alive)


@dataclass(frozen=True)
class Scene:
    """A body ready to simulate.

    Attributes:
        model: the compiled part (``Model``).
        positions: ``(N, 2)`` reference positions, m.
        meta: how the scene was built (horizon, m, h, preset, ...).
    """

    model: Model
    positions: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def volumes(self) -> np.ndarray:
        """``(N,)`` node volumes (areas per unit thickness), m^2."""
        return np.full(len(self.positions), self.meta["h"] ** 2)

    @property
    def n_nodes(self) -> int:
        return len(self.positions)

    @property
    def material(self) -> Material:
        return self.model.material

    def attrs(self) -> dict:
        """Metadata with the current values of the array parameters."""
        m = self.model
        return {**self.meta, "c": float(m.material.c), "beta": float(m.material.beta),
                "rho": float(m.material.rho), "f0": float(m.loading.f0),
                "ramp_time": float(m.loading.ramp_time), "failure": bool(m.failure),
                "k": float(m.k), "kernel": m.kernel}

    def with_parameters(self, **values) -> "Scene":
        """A copy with new ``c``, ``beta``, ``rho``, ``f0`` or ``ramp_time`` (no recompile)."""
        m = self.model
        mat, load = m.material, m.loading
        dtype = jnp.asarray(mat.c).dtype
        conv = lambda x: jnp.asarray(x, dtype)
        mat = eqx.tree_at(lambda t: (t.c, t.beta, t.rho), mat,
                          tuple(conv(values.pop(k, getattr(mat, k))) for k in ("c", "beta", "rho")))
        load = eqx.tree_at(lambda t: (t.f0, t.ramp_time), load,
                           tuple(conv(values.pop(k, getattr(load, k))) for k in ("f0", "ramp_time")))
        if values:
            raise TypeError(f"unknown parameters {sorted(values)}")
        return replace(self, model=eqx.tree_at(lambda t: (t.material, t.loading), m, (mat, load)))

    def energy(self, u, material: Material | None = None):
        """Strain energy ``PD^eps(u)``, J per m of thickness, for ``u`` (N, 2) in m."""
        return _jit_energy(self.model, self.model.bonds.to_state(u), material or self.material)

    def force(self, u, material: Material | None = None):
        """Internal force density ``L(u)`` (N, 2), N/m^3, without body force."""
        f = _jit_force(self.model, self.model.bonds.to_state(u), material or self.material)
        return self.model.bonds.from_state(f)

    def body_force(self, t):
        """Body force ``b(x, t)`` (N, 2), N/m^3."""
        return self.model.bonds.from_state(self.model.loading.body_force(t))


@eqx.filter_jit
def _jit_energy(model, u, material):
    return _energy.strain_energy(u, model.bonds, material)


@eqx.filter_jit
def _jit_force(model, u, material):
    return model.internal_force(u, None, material)
