"""The scene model: regions, pre-cracks, loads and boundary conditions, mirror, damage, probes."""

import dataclasses
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pdjax
from pdjax.dynamics import diagnostics
from pdjax.dynamics.stepper import initial_state, rollout
from pdjax.dynamics.time_functions import time_function
from pdjax.scenes.spec import Body, Load, MaterialSpec, PreCrack, Probe, Region, Run, SceneSpec, Symmetry

EDGE = lambda e, **kw: Region("edge", edge=e, **kw)


def plate(loads=(), holes=(), cracks=(), mirror=None, failure=False, probes=(), layout="stencil",
          no_fail=(), height=0.04, **kw):
    """A small glass-like plate (h = 1 mm, 40 x 40 cells)."""
    return SceneSpec(horizon=4e-3, m=4, body=Body(0.04, height, (0.0, -height / 2), holes, cracks),
                     material=MaterialSpec(7.2e10, 4.0, 2440.0, failure=failure, no_fail=no_fail),
                     run=Run(2e-6, save_every=1e-6), loads=tuple(loads), symmetry=Symmetry(mirror), probes=tuple(probes),
                     layout=layout, **kw)


def frame_dict(*args):
    """``diagnostics.frame``'s series and node fields in one dict."""
    series, nodes = diagnostics.frame(*args)
    return {**series, **nodes}


def run(scene, n_steps, dt=None, n_frames=1, fields=("u",)):
    dt = dt or 0.3 * pdjax.critical_time_step(scene.model)
    state = initial_state(scene.model)
    frame = lambda m, s: frame_dict(m, s, dt, True, fields)
    return jax.jit(lambda s: rollout(scene.model, s, dt, n_steps // n_frames, n_frames, frame))(state)


@pytest.mark.parametrize("kind,spec,t,expected", [
    ("constant", "constant", 1.0, 1.0),
    ("ramp", {"kind": "ramp_hold", "ramp_time": 2.0}, 1.0, 0.5),
    ("held", {"kind": "ramp_hold", "ramp_time": 2.0}, 3.0, 1.0),
    ("linear", {"kind": "linear", "rate": 4.0}, 0.25, 1.0),
    ("before", {"kind": "step", "start": 1.0}, 0.5, 0.0),
    ("after", {"kind": "step", "start": 1.0}, 1.5, 1.0),
    ("sine", {"kind": "sine", "frequency": 0.25}, 1.0, 1.0),
    ("table", {"kind": "tabulated", "times": [0.0, 1.0, 3.0], "values": [0.0, 2.0, 0.0]}, 2.0, 1.0),
])
def test_time_functions(kind, spec, t, expected):
    f = time_function(spec)
    assert float(f(jnp.asarray(t))) == pytest.approx(expected, abs=1e-12)


def test_time_function_rate_is_the_derivative():
    f = time_function({"kind": "sine", "frequency": 3.0, "phase": 0.2})
    t, d = 0.1, 1e-6
    fd = (float(f(jnp.asarray(t + d))) - float(f(jnp.asarray(t - d)))) / (2 * d)
    assert float(f.rate(jnp.asarray(t))) == pytest.approx(fd, rel=1e-8)


@pytest.mark.parametrize("spec", [{"kind": "wave"}, {"kind": "ramp_hold"}, {"kind": "ramp_hold", "ramp_time": -1},
                                  {"kind": "step", "start": 1, "width": 2}, 3.0,
                                  {"kind": "tabulated", "times": [0, 0], "values": [1, 2]}])
def test_bad_time_functions_are_refused(spec):
    with pytest.raises(ValueError):
        time_function(spec)


def test_angled_precrack_removes_exactly_the_crossing_bonds():
    crack = PreCrack((0.010137, -0.009671), (0.030313, 0.012071))  # ends off lattice lines (no ties)
    scene = pdjax.build(plate(cracks=(crack,), layout="padded"))
    b = scene.model.bonds
    x = scene.positions
    i, k = np.nonzero(np.asarray(b.valid))
    p, q = x[i], x[np.asarray(b.neighbours)[i, k]]
    from pdjax.model.geometry import segments_cross
    assert not segments_cross(p, q, crack.start, crack.end).any()
    plain = pdjax.build(plate(layout="padded"))
    assert plain.meta["n_bonds"] > scene.meta["n_bonds"]
    assert plain.n_nodes == scene.n_nodes  # a pre-crack removes no node


@pytest.mark.parametrize("hole", [Region("disc", center=(0.02, 0.0), radius=5e-3),
                                  Region("polygon", vertices=((0.0103, -0.0052), (0.0297, -0.0048), (0.0201, 0.0083)))])
def test_holes_remove_nodes_and_the_bonds_through_them(hole):
    from pdjax.scenes.builder import region_geometry
    scene = pdjax.build(plate(holes=(hole,), layout="padded"))
    geom = region_geometry(hole)
    x = scene.positions
    assert not geom.contains(x).any()
    assert scene.n_nodes < 40 * 40
    b = scene.model.bonds
    i, k = np.nonzero(np.asarray(b.valid))
    p, q = x[i], x[np.asarray(b.neighbours)[i, k]]
    ts = np.linspace(0.0, 1.0, 41)[:, None, None]
    assert not geom.contains(p[None] + ts * (q - p)[None]).any()


def test_traction_on_an_edge_has_the_traction_times_length_as_resultant():
    T = 1.5e6
    scene = pdjax.build(plate(loads=[Load("traction", EDGE("left"), (-T, 0.0), "pull")]))
    b = np.asarray(scene.body_force(1.0))
    total = (b * scene.volumes[:, None]).sum(0)
    assert total[0] == pytest.approx(-T * 0.04, rel=1e-12)
    assert total[1] == 0.0


def test_initial_velocity_of_the_whole_body_is_a_rigid_translation():
    v0 = (3.0, -2.0)
    scene = pdjax.build(plate(loads=[Load("initial_velocity", Region("rectangle", x=(0, 0.04), y=(-0.02, 0.02)), v0)]))
    dt = 0.3 * pdjax.critical_time_step(scene.model)
    state, frames = run(scene, 40, dt, 2, fields=("u",))
    t = float(frames["t"][-1])
    np.testing.assert_allclose(np.asarray(frames["u"][-1]), np.broadcast_to(np.array(v0) * t, (scene.n_nodes, 2)),
                               rtol=1e-12)
    assert float(frames["strain_energy"][-1]) < 1e-20
    K = 0.5 * 2440.0 * 0.04 * 0.04 * (9 + 4)
    assert float(frames["kinetic_energy"][-1]) == pytest.approx(K, rel=1e-12)


def _driven_strip(dt_fraction):
    strip = EDGE("left", depth=2e-3)
    scene = pdjax.build(plate(loads=[Load("velocity", strip, (2.0, 0.0), "hammer", components=(1,))]))
    dt = dt_fraction * pdjax.critical_time_step(scene.model)
    n = int(round(60 * 0.3 / dt_fraction)) * 4
    return scene, run(scene, n, dt, 4, fields=("u",))[1]


def test_prescribed_velocity_moves_its_region_and_balances_energy():
    scene, frames = _driven_strip(0.3)
    x = scene.positions
    driven = x[:, 0] < 2e-3
    t = np.asarray(frames["t"])
    u = np.asarray(frames["u"])
    np.testing.assert_allclose(u[:, driven, 0], 2.0 * t[:, None] * np.ones(driven.sum()), rtol=1e-12)
    assert np.abs(u[-1, ~driven, 0]).max() > 0  # the wave has left the strip
    W = np.asarray(frames["external_work"])
    E = np.asarray(frames["kinetic_energy"] + frames["strain_energy"])
    K0 = 0.5 * 2440.0 * 2.0**2 * driven.sum() * 1e-6  # the strip starts at its speed
    assert W[-1] > 0.1 * K0
    # the balance K + PD - K0 = W holds to the scheme's order, second: halving dt divides the
    # residual by 4.  Measured: 1.90e-2 of W at dt = 0.3 x the limit, ratios 0.2446 (0.3 ->
    # 0.15) and 0.2487 (0.15 -> 0.075), the gap to 1/4 itself shrinking ~4x (the O(dt^4)
    # term); 0.25 +- 0.01 holds the measured ratio with a 2x margin on its gap, and a
    # first-order term (ratio 0.5) or one that does not shrink (ratio 1) fails.  The residual
    # is almost constant in time (the strip's impulsive start); its bound is the measured
    # value plus 10%.
    coarse = np.abs(E - K0 - W).max()
    _, fine = _driven_strip(0.15)
    fine_res = np.abs(np.asarray(fine["kinetic_energy"] + fine["strain_energy"]) - K0
                      - np.asarray(fine["external_work"])).max()
    assert coarse < 0.021 * W[-1]
    assert fine_res / coarse == pytest.approx(0.25, abs=0.01)


def test_clamped_edge_with_an_initial_velocity_conserves_energy():
    loads = [Load("displacement", EDGE("bottom", depth=2e-3), (0.0, 0.0), "clamp"),
             Load("initial_velocity", Region("rectangle", x=(0.0, 0.04), y=(0.0, 0.02)), (0.0, 1.0))]
    scene = pdjax.build(plate(loads=loads))
    state, frames = run(scene, 300, None, 3, fields=("u",))
    x = scene.positions
    clamped = x[:, 1] < -0.02 + 2e-3
    assert np.abs(np.asarray(frames["u"])[:, clamped]).max() == 0.0
    E = np.asarray(frames["kinetic_energy"] + frames["strain_energy"])
    K0 = 0.5 * 2440.0 * 1.0 * (x[:, 1] > 0).sum() * 1e-6
    assert np.abs(E / K0 - 1).max() < 1e-3
    assert np.abs(np.asarray(frames["external_work"])).max() < 1e-9 * K0


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_mirrored_run_equals_the_full_body():
    crack = PreCrack((0.0, 0.0), (0.015, 0.0))
    loads = [Load("traction", EDGE("top"), (0.0, 4e6), "top", {"kind": "ramp_hold", "ramp_time": 1e-6}),
             Load("traction", EDGE("bottom"), (0.0, -4e6), "bottom", {"kind": "ramp_hold", "ramp_time": 1e-6})]
    full = pdjax.build(plate(loads=loads, cracks=(crack,), failure=True))
    half = pdjax.build(plate(loads=loads, cracks=(crack,), failure=True, mirror=0.0))
    assert half.n_nodes * 2 == full.n_nodes
    dt = 0.3 * pdjax.critical_time_step(full.model)
    fields = ("u", "damage")
    _, ff = run(full, 400, dt, 2, fields)
    _, fh = run(half, 400, dt, 2, fields)
    upper = full.positions[:, 1] > 0
    np.testing.assert_allclose(np.asarray(fh["u"]), np.asarray(ff["u"])[:, upper], atol=1e-10 * np.abs(ff["u"]).max())
    np.testing.assert_allclose(np.asarray(fh["damage"]), np.asarray(ff["damage"])[:, upper], atol=1e-12)
    for key in ("strain_energy", "kinetic_energy", "external_work"):
        np.testing.assert_allclose(np.asarray(fh[key]), np.asarray(ff[key]), rtol=1e-9)


@pytest.mark.parametrize("kwargs,match", [
    (dict(loads=[Load("traction", EDGE("top"), (0.0, 1e6))]), "traction loads are not symmetric"),
    (dict(cracks=(PreCrack((0.0, 0.005), (0.01, 0.005)),)), "pre-cracks or holes"),
    (dict(holes=(Region("disc", center=(0.02, 0.005), radius=3e-3),)), "holes are not symmetric"),
    (dict(mirror=0.005), "not symmetric about x2 = 0.005"),
    (dict(loads=[Load("velocity", EDGE("left", y=(0.0, 0.01)), (1.0, 0.0))]), "velocity loads"),
])
def test_a_mirror_the_scene_breaks_is_refused(kwargs, match):
    kwargs.setdefault("mirror", 0.0)
    with pytest.raises(ValueError, match=match):
        pdjax.build(plate(**kwargs))


def test_no_fail_region_keeps_its_bonds(rng):
    keep = (EDGE("top", depth=4e-3), EDGE("bottom", depth=4e-3))
    for layout in ("stencil", "padded"):
        scene = pdjax.build(plate(failure=True, no_fail=keep, layout=layout))
        m = scene.model
        b = m.bonds
        u = b.to_state(jnp.asarray(rng.normal(size=(scene.n_nodes, 2)) * 3e-6))
        _, alive = m.force_and_failure(u, b.valid)
        S = np.asarray(b.bond_strain(u))
        over = np.abs(S) > m.k * np.asarray(m.material.critical_strain(b.sqrt_r))
        breakable = np.asarray(m.breakable)
        valid = np.asarray(b.valid)
        assert (valid & over & breakable).any() and (valid & over & ~breakable).any()
        np.testing.assert_array_equal(np.asarray(alive), valid & ~(over & breakable))
        if layout == "padded":  # exempt: exactly the bonds with a node in a no-fail layer
            fixed = np.abs(scene.positions[:, 1]) > 0.02 - 4e-3
            both = fixed[:, None] | fixed[np.asarray(b.neighbours)]
            np.testing.assert_array_equal(~breakable & valid, both & valid)


def test_damage_is_the_broken_weight_fraction_on_both_layouts(rng):
    scenes = [pdjax.build(plate(failure=True, layout=lay)) for lay in ("stencil", "padded")]
    u = rng.normal(size=(scenes[0].n_nodes, 2)) * 2e-6
    out = []
    for scene in scenes:
        m = scene.model
        state = initial_state(m, u0=u)
        f = frame_dict(m, state, 1e-9, True, ("damage",))
        out.append(np.asarray(f["damage"]))
    np.testing.assert_allclose(out[0], out[1], atol=1e-12)
    assert 0 < out[0].mean() < 1 and out[0].min() >= 0 and out[0].max() <= 1
    # brute force on the padded table: the weight of softened bonds over all bonds, per node
    m = scenes[1].model
    b, mat = m.bonds, m.material
    S = np.asarray(b.bond_strain(jnp.asarray(u)))
    soft = np.abs(S) >= np.asarray(mat.critical_strain(b.sqrt_r))
    w = np.where(np.asarray(b.valid), np.asarray(b.coef), 0.0)
    np.testing.assert_allclose(out[1], (w * soft).sum(1) / w.sum(1), rtol=1e-12)
    zero = frame_dict(m, initial_state(m), 1e-9, True, ("damage",))
    assert float(np.abs(np.asarray(zero["damage"])).max()) == 0.0


def test_probes_read_the_node_and_the_internal_forces_cancel(rng):
    probes = [Probe("centre", "point", at=(0.0201, 0.0004)),
              Probe("all", "force", region=Region("rectangle", x=(0.0, 0.04), y=(-0.02, 0.02))),
              Probe("left", "force", region=EDGE("left"))]
    scene = pdjax.build(plate(probes=probes))
    u = rng.normal(size=(scene.n_nodes, 2)) * 1e-7
    f = frame_dict(scene.model, initial_state(scene.model, u0=u), 1e-9, True, ("u",))
    n = int(np.argmin(np.sum((scene.positions - [0.0201, 0.0004]) ** 2, 1)))
    assert float(f["centre_u1"]) == u[n, 0] and float(f["centre_u2"]) == u[n, 1]
    L = np.asarray(scene.force(u)) * scene.volumes[:, None]
    assert abs(float(f["all_f1"])) < 1e-9 * np.abs(L).sum()  # Newton's third law
    left = scene.positions[:, 0] < 4e-3
    assert float(f["left_f2"]) == pytest.approx(L[left, 1].sum(), rel=1e-10)


def test_float64_scene_needs_x64_and_import_leaves_jax_alone():
    code = ("import jax, pdjax, pytest\n"
            "assert not jax.config.jax_enable_x64\n"
            "with pytest.raises(ValueError, match='64-bit mode'):\n"
            "    pdjax.sen(horizon=0.01, precision='float64')\n"
            "s = pdjax.sen(horizon=0.01, precision='float32')\n"
            "assert str(s.material.c.dtype) == 'float32'\n"
            "assert not jax.config.jax_enable_x64\n")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_sen_notches():
    from conftest import small_sen
    slit, rect, rounded = (small_sen(notch=n, layout="padded") for n in ("slit", "rectangle", "rounded"))
    nx, ny = slit.meta["grid_shape"]
    assert slit.n_nodes == nx * ny
    assert rect.n_nodes < rounded.n_nodes < slit.n_nodes
    eps = 0.01
    x = rounded.positions
    assert not np.any((x[:, 0] < 0.025 - eps) & (np.abs(x[:, 1]) < eps))
    assert not np.any((x[:, 0] - (0.025 - eps)) ** 2 + x[:, 1] ** 2 < eps**2)
    assert np.any((x[:, 0] > 0.025 - eps) & (x[:, 0] < 0.025) & (np.abs(x[:, 1]) < eps))  # corners kept
    from pdjax.scenes.sen import sen_spec
    from pdjax.scenes.spec import spec_tree
    spec = sen_spec(horizon=0.01)
    assert spec_tree(spec)["body"]["precracks"][0] == {"start": (0.0, 0.0), "end": (0.025, 0.0)}


def test_elastic_compression_is_the_quadratic_below_zero_and_fails_in_tension_only(rng):
    from pdjax.model.energy import internal_force, strain_energy
    from pdjax.model.fused import fused_force
    coh = pdjax.build(plate(failure=True))
    spec = plate(failure=True)
    ela = pdjax.build(dataclasses.replace(spec, material=dataclasses.replace(spec.material, compression="elastic")))
    b, mat = ela.model.bonds, ela.material
    u = b.to_state(jnp.asarray(rng.normal(size=(ela.n_nodes, 2)) * 3e-6))  # deep into softening
    ref = internal_force(u, b, mat)
    fast = fused_force(u, b, mat)
    assert float(jnp.max(jnp.abs(fast - ref))) <= 1e-10 * float(jnp.max(jnp.abs(ref)))
    S = b.bond_strain(u)
    expect = jnp.sum(jnp.where(b.valid, b.coef * jnp.where(S < 0, mat.c * mat.beta * (b.sqrt_r * S) ** 2,
                                                         mat.c * -jnp.expm1(-mat.beta * (b.sqrt_r * S) ** 2)), 0.0))
    assert float(strain_energy(u, b, mat)) == pytest.approx(float(expect), rel=1e-12)
    assert float(strain_energy(u, b, mat)) > float(strain_energy(u, b, coh.material))  # no softening in compression
    squeeze = b.to_state(jnp.asarray(-ela.positions * 1e-2))  # 1% uniform compression: far past S_c
    _, alive_e = ela.model.force_and_failure(squeeze, b.valid)
    _, alive_c = coh.model.force_and_failure(squeeze, b.valid)
    assert bool(jnp.all(alive_e == b.valid)) and not bool(jnp.any(alive_c))
    _, alive_t = ela.model.force_and_failure(-squeeze, b.valid)
    assert not bool(jnp.any(alive_t))
