import pytest
"""``identify`` with failure on: bonds break inside the observed window and the fit still
recovers the constant that made the observations, to the accuracy its stopping rule gives."""

import jax.numpy as jnp
import numpy as np

import pdjax
from pdjax.inverse.observe import interpolation

T_END, SAVE = 40e-6, 10e-6


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_identify_recovers_c_while_bonds_break():
    """The 4 x 4 cm plate of tests/test_inverse.py at m = 2 (32 nodes of the mirrored half),
    loaded at f0 = 1e12 Pa/s to 20 us, failure at k = 2: 29 bonds are broken at 30 us and 33
    at 40 us.  A bond breaks at ``|S| = k S_c``, where its force is ``k exp(-(k^2 - 1)/2)`` of
    its peak (force ~ ``S exp(-beta r S^2)``, peak at ``S_c``): 0.45 at k = 2, so the breaks
    shape what is observed (measured: failure off moves the observations by 2% of their
    largest value; at the default k = 10, 3e-21 of the peak, by nothing float64 resolves).
    The observations are made with ``c`` 1.1 times the scene's; the fit starts 20% above it.

    Tolerance.  ``S_c`` depends on ``beta`` only, so the break threshold does not move with
    ``c``, and near the true ``c`` the bonds break at the same steps as in the observed run:
    there the misfit is smooth with a zero minimum, ``r(theta) = J delta + O(delta^2)``
    (``theta = log c``, ``delta = theta - log c_true``, ``r`` the residuals over the
    observations' largest magnitude), so the loss is ``L = a delta^2 (1 + O(delta))`` with
    ``a = mean(J^2)``.  ``identify`` stops when no step along its direction lowers the loss or
    the loss falls by less than a part in 1e12; each iteration near the answer cuts the loss
    by orders of magnitude (superlinear), so it stops at the loss's floor ``L_f`` (with rtol =
    1e-3 too, measured), and ``|delta| <= sqrt(L_f / a)``, plus two float64 ulps of ``c`` for
    the representation of the answer.  ``J`` is taken by central differences of the run at
    a step of 1e-7 in ``theta`` (truncation ~1e-14, round-off ~1e-9 of ``J``); the two
    one-sided differences differ by ``step J'' / J``, 3.6e-7 of ``J`` (measured; checked below
    1e-5), where a break moved between the three runs would make them differ by a part in 10
    or more.  Measured: 11 iterations, ``L`` from 1.7e-3 to 1.8e-33, ``sqrt(L_f / a) =
    2.5e-16``, the error 2.2e-16.
    """
    sc = pdjax.sen(horizon=0.01, m=2, width=0.04, height=0.04, notch_length=0.01, failure=True, k=2.0,
                   ramp_time=20e-6, symmetric=True, f0=1e12)
    assert str(sc.material.c.dtype) == "float64"
    xs, ys = np.linspace(0.005, 0.035, 3), np.linspace(-0.015, 0.015, 3)
    pts = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    at_points = interpolation(sc, pts)

    def run(c):
        """``simulate`` (one compile serves every ``c``) and its snapshots at the points: the
        frames ``observe`` gives (the same step; measured equal to 1e-16 of their largest)."""
        res = pdjax.simulate(sc.with_parameters(c=c), t_end=T_END, dt="auto", save_every=SAVE, progress=False)
        frames = [np.asarray(at_points(jnp.asarray(u))) for u in res.snapshots["u"]]
        return np.asarray(res.series["failed_bonds"]), np.stack(frames)

    true = 1.1 * float(sc.material.c)
    failed, observed = run(true)
    assert failed[0] == 0 and failed[-1] > 0, failed  # bonds break during the observed window
    fit = pdjax.identify(sc, pts, observed, params=("c",), start={"c": 1.2 * true}, steps=60, save_every=SAVE)
    assert fit.converged

    scale, step = np.abs(observed).max(), 1e-7
    u = {s: run(fit.params["c"] * np.exp(s * step))[1] for s in (-1, 0, 1)}
    forward, backward = (u[1] - u[0]) / (step * scale), (u[0] - u[-1]) / (step * scale)
    assert np.linalg.norm(forward - backward) <= 1e-5 * np.linalg.norm(forward)
    a = np.mean(((forward + backward) / 2) ** 2)
    floor = np.sqrt(fit.loss_history[-1] / a)
    assert floor < 1e-12  # the fit reached the floor of the misfit, not a stall above it
    assert abs(np.log(fit.params["c"] / true)) <= floor + 2 * np.finfo(float).eps
