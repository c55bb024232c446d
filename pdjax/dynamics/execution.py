"""Where a run's state lives and how it advances: the execution contract of the driver.

The run driver (``pdjax.driver.simulate``) sets a run up, steps it, saves, checkpoints,
resumes and closes it, the same way whatever executes the steps.  An ``Execution`` is the
part that differs: one device (``LocalExecution``, here) or a device mesh
(``pdjax.parallel.execution.ShardExecution``).  A new execution (several GPUs of another
kind, a 3-D state) implements this class; the driver does not change.

Contract: an execution state is opaque to the driver.  ``start`` makes one from a global
``State`` (or rest), ``advance`` runs ``n`` steps and returns the frame of the new state as
``(series, nodes)``, ``value`` and ``node_field`` bring one series value or node field to
the host, ``gather`` returns the global ``State`` (checkpoints, ``Result.state``).
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import diagnostics
from .stepper import State, initial_state, rollout, step, steps


class Execution(abc.ABC):
    """How a run's steps are executed (see the module docstring).

    Attributes:
        positions, volumes: the nodes this process writes, ``(N, d)`` m and ``(N,)``.
        attrs: attributes the results file adds (devices, parts).
        tracks_cracks: whether the whole softening zone is on this host (the crack tracker
            needs it).
        resumable: whether checkpoints and resume are available.
    """

    positions: np.ndarray
    volumes: np.ndarray
    attrs: dict
    tracks_cracks: bool = True
    resumable: bool = True

    def path(self, out: str) -> str:
        """The results file this process writes for ``out``."""
        return out

    @abc.abstractmethod
    def start(self, state: State | None):
        """The execution state of a global ``State`` (None: rest, or the scene's initial velocity)."""

    @abc.abstractmethod
    def first_frame(self, xs, dt, fields: tuple):
        """The frame of ``xs`` itself, snapshot fields included: ``(series, nodes)``."""

    @abc.abstractmethod
    def advance(self, xs, dt, n_steps: int, snapshot: bool, fields: tuple):
        """``n_steps`` steps, then the frame: ``(xs, series, nodes)``."""

    def advance_series(self, xs, dt, n_steps, n_frames: int, fields: tuple):
        """``n_frames`` blocks of ``n_steps`` steps (an int, or a tuple of each block's steps:
        frames at the nearest steps, ``timeline.save_blocks``), a frame without snapshot
        after each: ``(xs, frames)``, ``frames`` opaque until ``unstack``.  This default
        dispatches one block at a time; an execution may compile them into one program."""
        frames = []
        for n in (n_steps if isinstance(n_steps, tuple) else (n_steps,) * n_frames):
            xs, series, nodes = self.advance(xs, dt, n, False, fields)
            frames.append((series, nodes))
        return xs, frames

    def unstack(self, frames) -> list:
        """The frames of ``advance_series`` as ``[(series, nodes), ...]``."""
        return frames

    @abc.abstractmethod
    def gather(self, xs) -> State:
        """The global ``State`` of ``xs``."""

    def value(self, series, name: str):
        """One series value on the host (a Python scalar)."""
        return np.asarray(series[name]).item()

    def node_field(self, nodes, name: str) -> np.ndarray:
        """One node field of this process's nodes on the host."""
        return np.asarray(nodes[name])

    def locate_nonfinite(self, start, dt, n_steps: int, dt_s: float) -> str:
        """Where, in the block of ``n_steps`` from ``start``, the state became NaN/Inf."""
        step0 = int(self.value({"step": start.step}, "step"))
        return (f"between steps {step0} and {step0 + n_steps} (t = {step0 * dt_s * 1e6:.4f} to "
                f"{(step0 + n_steps) * dt_s * 1e6:.4f} us)")


class LocalExecution(Execution):
    """One device, unsharded: the scene's ``Model`` as it is."""

    def __init__(self, scene):
        self.model = scene.model
        self.positions, self.volumes = scene.positions, scene.volumes
        self.attrs = {}

    def start(self, state):
        return initial_state(self.model) if state is None else state

    def first_frame(self, xs, dt, fields):
        return _advance(self.model, xs, dt, jnp.zeros((), jnp.int32), True, tuple(fields))[1]

    def advance(self, xs, dt, n_steps, snapshot, fields):
        xs, (series, nodes) = _advance(self.model, xs, dt, jnp.asarray(n_steps, jnp.int32), snapshot, tuple(fields))
        return xs, series, nodes

    def advance_series(self, xs, dt, n_steps, n_frames, fields):
        """One compiled program for all ``n_frames`` blocks, the frames stacked on the device
        (blocks of several lengths: their steps an argument, so one program per batch size)."""
        if isinstance(n_steps, tuple):
            return _advance_series_counts(self.model, xs, dt, jnp.asarray(n_steps, jnp.int32))
        return _advance_series(self.model, xs, dt, n_steps, n_frames)

    def unstack(self, frames):
        series, nodes = jax.device_get(frames)  # one transfer for the whole batch
        pick = lambda d, i: {k: v[i] for k, v in d.items()}
        return [(pick(series, i), pick(nodes, i)) for i in range(len(series["t"]))]

    def gather(self, xs):
        return xs

    def locate_nonfinite(self, start, dt, n_steps, dt_s):
        """Replays the block step by step to name the first non-finite step."""
        flags = np.asarray(_finite_steps(self.model, start, dt, n_steps))
        bad = int(start.step) + int(np.argmin(flags)) + 1
        return f"at step {bad} (t = {bad * dt_s * 1e6:.4f} us)"


@eqx.filter_jit
def _advance(model, state, dt, n_steps, snapshot: bool, fields: tuple):
    """``n_steps`` steps (a traced count), then the frame: one program for every block length
    of a run with these fields, the first frame's 0 steps included (the frame of a snapshot
    was a second program, 3 s of compile for the SEN on 2 cores)."""
    state = steps(model, state, dt, n_steps)
    return state, diagnostics.frame(model, state, dt, snapshot, fields)


@eqx.filter_jit
def _advance_series(model, state, dt, n_steps: int, n_frames: int):
    frame = lambda mdl, s: diagnostics.frame(mdl, s, dt, False, ())
    return rollout(model, state, dt, n_steps, n_frames, frame)


@eqx.filter_jit
def _advance_series_counts(model, state, dt, counts):
    """``_advance_series`` with ``counts[i]`` steps before frame ``i``."""
    frame = lambda s: diagnostics.frame(model, s, dt, False, ())

    def block(s, n):
        s = steps(model, s, dt, n)
        return s, frame(s)

    return jax.lax.scan(block, state, counts)


@eqx.filter_jit
def _finite_steps(model, state, dt, n_steps: int):
    def body(s, _):
        s = step(model, s, dt)
        return s, jnp.all(jnp.isfinite(s.u)) & jnp.all(jnp.isfinite(s.v))
    return jax.lax.scan(body, state, None, length=n_steps)[1]
