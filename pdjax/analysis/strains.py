"""The paper's hypotheses 1 to 3 measured on the bond strains of saved displacements.

``strain_conditions(path, t)`` rebuilds the run's bonds, recomputes every bond strain ``S``
from the snapshot ``u`` nearest ``t`` and reports (full body; a mirrored half counts each
crossing bond once):

* **Hypothesis 1** (for ``x`` in ``SZ``: ``|S| >= S_c`` for every bond crossing ``x2 = 0``,
  ``|S| < S_c`` for every bond on one side): among the bonds with an end in ``SZ``, the
  fraction of crossing bonds that are softened (``crossing_softened``) and of same-side
  bonds that are not (``same_side_elastic``); both also behind the process zone, for nodes
  with ``x1 <= l(t) - eps`` (``..._behind``).
* **Hypothesis 2** (``SZ = F``: once bonds soften they fail, ``|S| > S_+ = k S_c``): from
  the snapshot fields ``softening`` and ``failed``, ``|F & SZ| / |SZ|`` and ``|F| / |SZ|``.
* **Hypothesis 3** (across the crack line the mean strain grows as ``1/eps``): the
  nonlocal mean strain ``s(x) = 1/(eps^2 pi) int_H (|y-x|/eps) J S dy`` at the ``SZ``
  nodes of the first row above the line, ``l0 + eps <= x1 <= l(t) - eps``: its minimum and
  mean, and ``eps`` times them (``alpha``: about constant across horizons if ``s ~ 1/eps``);
  and the fraction of those nodes whose ``u2`` points away from the line.
"""

from __future__ import annotations

import math

import numpy as np

from ..io.hdf5 import open_results
from .runs import open_run


def _bond_arrays(scene, u):
    """Per bond slot, on the bond grid: strain, softened, crossing, valid, first-node and
    second-node positions, and the weight ``J/(eps^3 pi) h^2 Vbar r`` of the mean strain."""
    import jax.numpy as jnp

    from ..model.energy import softened_bonds

    model = scene.model
    bonds = model.bonds
    dtype = jnp.asarray(model.material.c).dtype
    us = bonds.to_state(jnp.asarray(u, dtype))
    S = bonds.bond_strain(us)
    soft = softened_bonds(S, bonds, model.material)
    return bonds, np.asarray(S), np.asarray(soft), np.asarray(bonds.valid)


def _line_tip(scene):
    """The scene's crack-tip diagnostic along its crack line (its bonds crossing the line)."""
    from ..dynamics.probes import LineTip
    for probe in scene.model.probes:
        if isinstance(probe, LineTip):
            return probe
    raise ValueError("strain_conditions needs a scene with a crack line (the SEN's [crack_line])")


def _node_field(bonds, values):
    """Per state node: the sum over its bonds (both ends) of a bond-grid field (numpy)."""
    import jax.numpy as jnp
    return np.asarray(bonds.node_sum(jnp.asarray(values)))


def strain_conditions(path, t: float) -> dict:
    """The module docstring's numbers for the snapshot of ``path`` nearest ``t`` (s)."""
    import jax.numpy as jnp

    from .energy_release import scene_of

    run = open_run(path)
    k = run.snapshot_index(t)
    if k is None:
        return {"t": t, "t_used": None}
    f = open_results(run.path)
    with f:
        g = f["snapshots"]
        u = g["u"][k]
        sz_nodes = g["softening"][k].astype(bool)
        failed = g["failed"][k].astype(bool) if "failed" in g else None
    t_used = float(run.snapshot_t[k])
    tip = run.tip_at(t_used)[0]
    eps, h, l0 = run.horizon, run.h, run.notch_length
    scene = scene_of(run.attrs)
    bonds, S, soft, valid = _bond_arrays(scene, u)
    index = np.asarray(bonds.index)

    def state(node_values):  # (N,) node values on the state grid (nx, ny), in float64 numpy
        out = np.zeros(bonds.state_shape[1:], np.asarray(node_values).dtype)
        out[index[0], index[1]] = node_values
        return out

    sz = state(sz_nodes)  # (nx, ny) state rows
    x1 = state(np.asarray(scene.positions, float)[:, 0])
    tol = 0.25 * h  # the tip and the bounds fall on node positions (the tip rounded in float32)
    G = bonds.ghost_rows
    # the bond grid: the state rows and, mirrored, their images in the ghost rows
    szb, x1b = (np.asarray(bonds.extend_nodes(jnp.asarray(a))) for a in (sz, x1))
    crossing = np.broadcast_to(np.asarray(_line_tip(scene).crossing), S.shape) & valid
    same = valid & ~crossing
    near = szb & (x1b <= tip - eps + tol)  # SZ nodes behind the process zone
    ends = bonds.neighbour_views(jnp.asarray(np.stack([szb, near])))  # the same at each slot's second node
    touch = np.stack([szb | np.asarray(e[0]) for e in ends])
    behind = np.stack([near | np.asarray(e[1]) for e in ends])
    count = lambda m: float(np.sum(m))  # each slot once: a mirrored half's crossing slot is one full-body bond

    def frac(num, den):
        d = count(den)
        return None if d == 0 else count(num) / d

    out = {"t": t, "t_used": t_used, "tip": tip,
           "crossing_softened": frac(crossing & touch & soft, crossing & touch),
           "same_side_elastic": frac(same & touch & ~soft, same & touch),
           "crossing_softened_behind": frac(crossing & behind & soft, crossing & behind),
           "same_side_elastic_behind": frac(same & behind & ~soft, same & behind)}
    # hypothesis 2
    n_sz = int(sz_nodes.sum())
    if failed is not None and n_sz:
        out.update(failed_in_sz=float((failed & sz_nodes).sum() / n_sz), failed_over_sz=float(failed.sum() / n_sz))
    else:
        out.update(failed_in_sz=None, failed_over_sz=None)
    # hypothesis 3: the nonlocal mean strain at the SZ nodes of the first row above the line
    r = np.array([math.hypot(dx, dy) * h for dx, dy in bonds.offsets])
    coef = np.asarray(bonds.offset_weight) / 2 * r / h**2  # J/(eps^3 pi) h^2 Vbar r per slot (weights carry 2)
    mean_strain = _node_field(bonds, np.where(valid, S, 0.0) * coef[:, None, None])
    if G:
        sel = sz[:, 0] & (x1[:, 0] >= l0 + eps - tol) & (x1[:, 0] <= tip - eps + tol)
        s_line, u2_line = mean_strain[:, 0][sel], state(np.asarray(u)[:, 1])[:, 0][sel]
    else:
        pos = np.asarray(scene.positions)
        idx = np.nonzero((np.abs(pos[:, 1] - 0.5 * h) < 0.25 * h) & sz_nodes & (pos[:, 0] >= l0 + eps - tol)
                         & (pos[:, 0] <= tip - eps + tol))[0]
        ms_nodes = np.asarray(bonds.from_state(jnp.asarray(np.stack([mean_strain, mean_strain]))))[:, 0]
        s_line, u2_line = ms_nodes[idx], np.asarray(u)[idx, 1]
    if len(s_line):
        out.update(mean_strain_min=float(s_line.min()), mean_strain_mean=float(s_line.mean()),
                   alpha_min=float(eps * s_line.min()), alpha_mean=float(eps * s_line.mean()),
                   away_fraction=float(np.mean(u2_line > 0)), n_line=int(len(s_line)))
    else:
        out.update(mean_strain_min=None, mean_strain_mean=None, alpha_min=None, alpha_mean=None,
                   away_fraction=None, n_line=0)
    return out
