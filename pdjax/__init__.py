"""pdjax: a differentiable bond-based cohesive peridynamics engine on JAX.

Implements Lipton & Jha, "Classic dynamic fracture recovered as the limit of a nonlocal
peridynamic model: the single edge notch in tension".
"""

import jax

jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"

from .material import Material, continuum_constants, continuum_moduli, paper_constants  # noqa: E402
from .scene import Model, Scene  # noqa: E402
from .scenes import sen  # noqa: E402
from .stepper import State, initial_state, rollout, step  # noqa: E402
from .simulate import SimulationError, simulate  # noqa: E402
from .io import Result, read_results  # noqa: E402
from .stability import critical_time_step  # noqa: E402
from .calibration import calibrate  # noqa: E402

__all__ = ["Material", "Model", "Result", "Scene", "SimulationError", "State", "calibrate", "continuum_constants",
           "continuum_moduli", "critical_time_step", "read_results", "simulate",
           "initial_state", "paper_constants", "rollout", "sen", "step"]
