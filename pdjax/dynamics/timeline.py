"""A run's time axis: the time step, the end time and the save blocks.

The explicit scheme advances in blocks of ``save_every / dt`` steps, one frame saved after
each block (the last block may be shorter); where ``dt`` does not divide ``save_every`` a
frame is saved at the step nearest each multiple of ``save_every`` (``save_blocks``).  Everything here is checked on the host before
anything is compiled.
"""

from __future__ import annotations

import math
import os

import numpy as np

from .stability import critical_time_step

#: ``dt="auto"`` takes this fraction of the guaranteed-stable (Gershgorin) limit.  At
#: eps = 2.5 mm, dt = 0.41 x that limit (0.2 us) gives the same crack-tip history as the
#: paper's 0.02 us and a displacement within 3e-5 (benchmarks/accuracy.py).
AUTO_SAFETY = 0.4

#: Environment variable that caps the end time of every run (s): a smoke test of a script or
#: of the README's code blocks runs them as written, only shorter.  Unset: no cap.
T_END_MAX_ENV = "PDJAX_T_END_MAX"


def capped_t_end(t_end):
    """``t_end``, or ``$PDJAX_T_END_MAX`` (s) where that is set and smaller."""
    cap = os.environ.get(T_END_MAX_ENV)
    if not cap:
        return t_end
    try:
        cap = float(cap)
    except ValueError:
        raise ValueError(f"{T_END_MAX_ENV} must be a time in s, got {cap!r}") from None
    return min(t_end, cap) if isinstance(t_end, (int, float, np.floating)) else t_end


def check_time(name: str, value) -> None:
    """A positive finite number of seconds, or a ValueError naming ``name``."""
    if (isinstance(value, bool) or not isinstance(value, (int, float, np.floating))
            or not math.isfinite(value) or value <= 0):
        raise ValueError(f"{name} must be a positive finite number of seconds, got {value!r}")


def resolve_time_step(scene, dt, save_every: float | None = None, safety: float = AUTO_SAFETY) -> float:
    """A validated ``dt`` (s).  ``"auto"`` gives ``safety`` times the guaranteed-stable limit,
    rounded down so that a whole number of steps fills ``save_every``."""
    limit = critical_time_step(scene.model)
    if isinstance(dt, str):
        if dt != "auto":
            raise ValueError(f"dt must be a time step in s or 'auto', got {dt!r}")
        dt = safety * limit
        if save_every:
            dt = save_every / math.ceil(save_every / dt * (1 - 1e-12))
        return dt
    check_time("dt", dt)
    if dt > limit:
        raise ValueError(f"dt = {dt:.4g} s (run.dt in a deck) is above the stability limit {limit:.4g} s of "
                         f"this scene (linearised, Gershgorin bound); use dt <= {limit:.4g} or dt = 'auto'")
    return float(dt)


def save_blocks(t_end: float, dt: float, save_every: float) -> tuple[int, int, list[int]]:
    """``(steps in all, steps per save, the steps of each block)`` of a run to ``t_end``.

    Frame ``k`` is saved at the step nearest ``k save_every`` (``round(k save_every / dt)``,
    at least one step after the frame before), the last at the end of the run; its time in
    the file is that step's exact time, ``step dt``.  Where ``dt`` divides ``save_every``
    every block has ``save_every / dt`` steps (the last may be shorter); otherwise the
    blocks differ by one step (``dt = 0.3, save_every = 1``: 3, 4, 3, ...: frames at
    0.9, 2.1, 3.0, ...).  ``steps per save`` is ``round(save_every / dt)``."""
    n_total = int(round(t_end / dt))
    ratio = max(1.0, save_every / dt)
    per_save = max(1, int(round(ratio)))
    if abs(ratio - per_save) <= 1e-9 * ratio:  # dt divides save_every
        blocks = [per_save] * (n_total // per_save) + ([n_total % per_save] if n_total % per_save else [])
        return n_total, per_save, blocks
    saved = np.round(np.arange(1, int(n_total / ratio) + 2) * ratio).astype(np.int64)
    saved = saved[saved < n_total].tolist() + [n_total]
    return n_total, per_save, np.diff([0] + saved).astype(int).tolist()


def uniform_blocks(blocks: list) -> bool:
    """Whether every block but the last has the same number of steps (``dt`` divides
    ``save_every``)."""
    return len(set(blocks[:-1])) <= 1 and (len(blocks) < 2 or blocks[-1] <= blocks[0])


def check_run_times(t_end: float, save_every: float) -> None:
    """``t_end`` and ``save_every`` positive, and at least one save interval in the run."""
    check_time("t_end", t_end)
    check_time("save_every", save_every)
    if save_every > t_end * (1 + 1e-12):
        raise ValueError(f"save_every = {save_every:.4g} s is longer than t_end = {t_end:.4g} s "
                         f"(run.save_every, run.t_end in a deck): the run would save no frame after t = 0")
