"""``Scene``: what the user builds and runs, the compiled ``Model`` plus its description.

The ``Model`` (``dynamics/model.py``) holds the arrays that enter the compiled program;
``Scene`` adds the descriptive metadata (horizon, preset, sizes, the spec it was built from)
and the node-array API.  It never enters a jitted function itself, so changing its metadata
costs no compile.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..dynamics.model import Model
from ..model import energy as _energy
from ..model.material import Material


@dataclass(frozen=True)
class Scene:
    """A body ready to simulate.

    Attributes:
        model: the compiled part (``Model``).
        positions: ``(N, d)`` reference positions, m.
        meta: how the scene was built (horizon, m, h, preset, the spec as JSON, ...).
    """

    model: Model
    positions: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def volumes(self) -> np.ndarray:
        """``(N,)`` node volumes: m^2 (areas per unit thickness) in 2-D, m^3 in 3-D."""
        return np.full(len(self.positions), self.meta["h"] ** np.shape(self.positions)[1])

    @property
    def n_nodes(self) -> int:
        return len(self.positions)

    @property
    def material(self) -> Material:
        return self.model.material

    def attrs(self) -> dict:
        """Metadata with the current values of the array parameters (and, for a scene whose
        body forces all ramp, the paper's load rate ``f0`` = traction / ramp time)."""
        m = self.model
        out = {**self.meta, "c": float(m.material.c), "beta": float(m.material.beta),
               "rho": float(m.material.rho), "failure": bool(m.failure), "k": float(m.k), "kernel": m.kernel.name}
        for load in m.loading.forces + m.loading.prescribed:
            out[f"load_{load.name}"] = float(load.value)
        ramps = m.ramp_loads()
        if ramps and len(ramps) == len(m.loading.forces):
            first = m.loading.forces[ramps[0]]
            out["ramp_time"] = float(first.time.ramp_time)
            out["f0"] = float(first.value) / out["ramp_time"]
        out.pop("seeds", None)
        return out

    def with_parameters(self, **values) -> "Scene":
        """A copy with new ``c``, ``beta``, ``rho``, load values by load name, or (for ramped
        loads, the paper's form) ``f0`` (Pa/s) and ``ramp_time`` (s); no recompile
        (``Model.with_parameters``)."""
        return replace(self, model=self.model.with_parameters(**values))

    def energy(self, u, material: Material | None = None):
        """Strain energy ``PD^eps(u)``, J per m of thickness, for ``u`` (N, 2) in m."""
        return _jit_energy(self.model, self.model.bonds.to_state(u), material or self.material)

    def force(self, u, material: Material | None = None):
        """Internal force density ``L(u)`` (N, 2), N/m^3, without body force."""
        f = _jit_force(self.model, self.model.bonds.to_state(u), material or self.material)
        return self.model.bonds.from_state(f)

    def body_force(self, t):
        """Body force ``b(x, t)`` (N, 2), N/m^3."""
        t = jnp.asarray(t, jnp.asarray(self.material.c).dtype)
        return self.model.bonds.from_state(self.model.body_force(t))


@eqx.filter_jit
def _jit_energy(model, u, material):
    return _energy.strain_energy(u, model.bonds, material)


@eqx.filter_jit
def _jit_force(model, u, material):
    return model.internal_force(u, None, material)
