"""Body-force loading of the single edge notch (paper, section 8).

``b(x, t) = (0, +- f0 h(t) / delta)`` in layers of thickness ``delta`` (= eps) at the top
and bottom, with ``h(t) = min(t, t_ramp)`` in seconds (NOTES.md): the traction
``f0 h(t)`` ramps to ``f0 t_ramp`` (3.5 MPa for the paper) and is then held.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp


class Loading(eqx.Module):
    """Attributes:
        f0: load rate, Pa/s (traction ``f0 h(t)``).
        ramp_time: end of the linear ramp, s.
        profile: state-shaped ``+-1/delta`` in the load layers (y component), 1/m.
    """

    f0: jnp.ndarray
    ramp_time: jnp.ndarray
    profile: jnp.ndarray

    def ramp(self, t):
        """``h(t) = min(t, t_ramp)``, s."""
        return jnp.minimum(t, self.ramp_time)

    def body_force(self, t):
        """``b(x, t)`` in the state shape, N/m^3."""
        return self.f0 * self.ramp(t) * self.profile
