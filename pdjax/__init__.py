"""pdjax: a differentiable bond-based cohesive peridynamics engine on JAX.

Implements Lipton & Jha, "Classic dynamic fracture recovered as the limit of a nonlocal
peridynamic model: the single edge notch in tension", and a 2-D scene model with TOML decks.

``import pdjax`` leaves JAX's configuration alone.  A scene's precision follows JAX's mode
unless it is named: ``pdjax.sen()``, a ``SceneSpec`` or a deck without ``precision`` is float64
while JAX's 64-bit mode is on (``jax.config.update("jax_enable_x64", True)``), float32 otherwise.
An explicit ``precision="float64"`` with x64 off raises an error that says how to turn it on.
The calibration switches x64 on for itself, locally; the command line turns it on for float64.
"""

from ._version import __version__
from .calibration.fit import calibrate
from .compilation_cache import enable_compilation_cache
from .dynamics.model import Model
from .driver import simulate
from .dynamics.guards import SimulationError
from .dynamics.stability import critical_time_step
from .dynamics.stepper import State, initial_state, rollout, step
from .inverse import identify, observe
from .io.hdf5 import Result, read_results
from .model.material import Material, continuum_constants, continuum_moduli, paper_constants
from .scenes.builder import build
from .scenes.deck import load_deck, read_deck, run_deck
from .scenes.scene import Scene
from .scenes.sen import sen
from .scenes.spec import SceneSpec

__all__ = ["Material", "Model", "Result", "Scene", "SceneSpec", "SimulationError", "State", "__version__",
           "build", "calibrate", "enable_compilation_cache", "identify", "observe", "continuum_constants", "continuum_moduli", "critical_time_step",
           "initial_state", "load_deck", "paper_constants", "read_deck", "read_results", "rollout",
           "run_deck", "sen", "simulate", "step"]
