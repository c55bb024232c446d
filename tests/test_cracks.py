"""Crack tips, paths and speeds from synthetic softening zones (h = 1 mm, eps = 4 mm)."""

import numpy as np
import pytest

from pdjax.dynamics.cracks import CrackTips, crack_paths, crack_speed, crack_tips, track_tips

H, EPS = 1e-3, 4e-3
MM = 1e-3


def grid(xs=(0, 80), ys=(-30, 30)):
    """Grid indices and positions ``x0 + (i + 1/2) h``, with nodes on whole millimetres
    from ``xs[0]`` to ``xs[1] - 1`` and ``ys[0]`` to ``ys[1] - 1`` (mm)."""
    i, j = np.meshgrid(np.arange(xs[1] - xs[0]), np.arange(ys[1] - ys[0]), indexing="ij")
    index = np.stack([i.ravel(), j.ravel()], axis=1)
    x0 = np.array([xs[0], ys[0]]) * MM - H / 2
    return index, x0 + (index + 0.5) * H


def band(positions, a, b, half=1.0 * H):
    """Nodes within ``half`` of the segment a-b (mm), flat ends: a band 3 cells thick."""
    a, b = np.asarray(a) * MM, np.asarray(b) * MM
    length = np.linalg.norm(b - a)
    t = (b - a) / length
    rel = positions - a
    along = rel @ t
    across = rel @ np.array([-t[1], t[0]])
    return (along >= -1e-9) & (along <= length + 1e-9) & (np.abs(across) <= half + 1e-9)


def arm(start, angle_deg, length):
    a = np.radians(angle_deg)
    return (start[0] + length * np.cos(a), start[1] + length * np.sin(a))


def test_straight_band_has_one_tip_at_its_far_end():
    index, x = grid()
    soft = band(x, (10, 0), (60, 0))
    assert soft.sum() == 3 * 51
    found = crack_tips(index, x, soft, H, EPS, seeds=[(10 * MM, 0.0)])
    assert isinstance(found, CrackTips) and len(found) == 1
    assert found.tips.shape == (1, 2)
    assert abs(found.tips[0, 0] - 60 * MM) <= H and abs(found.tips[0, 1]) <= 1.5 * H
    assert found.lengths[0] == pytest.approx(50 * MM, abs=2 * H)
    assert found.component.tolist() == [0]
    np.testing.assert_array_equal(x[found.node], found.tips)


def test_unseeded_band_is_rooted_at_one_end():
    index, x = grid()
    found = crack_tips(index, x, band(x, (10, 0), (60, 0)), H, EPS)
    assert len(found) == 1
    assert min(abs(found.tips[0, 0] - 10 * MM), abs(found.tips[0, 0] - 60 * MM)) <= H
    assert found.lengths[0] == pytest.approx(50 * MM, abs=2 * H)


def y_band(x, fork=(40, 0), reach=25):
    """A stem from (10, 0) mm to the fork, then two arms at +-30 degrees; and the arm ends."""
    ends = [arm(fork, 30, reach), arm(fork, -30, reach)]
    return band(x, (10, 0), fork) | band(x, fork, ends[0]) | band(x, fork, ends[1]), ends


def test_y_band_has_two_tips_at_the_arm_ends():
    index, x = grid()
    soft, ends = y_band(x)
    found = crack_tips(index, x, soft, H, EPS, seeds=[(10 * MM, 0.0)])
    assert len(found) == 2 and set(found.component.tolist()) == {0}
    for end in ends:
        assert np.min(np.linalg.norm(found.tips - np.asarray(end) * MM, axis=1)) <= 2 * H
    # lengths are octile geodesics (module docstring): the 30 mm stem along x1 is exact, the
    # 25 mm arm at 30 degrees is cos 30 + (sqrt 2 - 1) sin 30 = 1.0731 times long, 56.83 mm
    # in all (Euclidean: 55 mm); the tip is a band node within one cell of the arm's flat
    # end, so the length is known to h = 1 mm (measured 56.38 mm).  And the path from the
    # root (10, 0) mm to the tip node runs straight along the stem, then the arm, so the
    # length is exactly the octile distance between them.
    octile = lambda d: np.max(np.abs(d), axis=-1) + (np.sqrt(2) - 1) * np.min(np.abs(d), axis=-1)
    arm_octile = 25 * (np.cos(np.radians(30)) + (np.sqrt(2) - 1) * np.sin(np.radians(30)))
    np.testing.assert_allclose(found.lengths, (30 + arm_octile) * MM, rtol=0, atol=H)
    np.testing.assert_allclose(found.lengths, octile(found.tips - np.array([10 * MM, 0.0])), rtol=1e-12)


def test_two_separate_bands_give_one_tip_each_sorted_by_length():
    index, x = grid()
    soft = band(x, (10, -15), (60, -15)) | band(x, (10, 15), (50, 15))
    found = crack_tips(index, x, soft, H, EPS, seeds=[(10 * MM, -15 * MM), (10 * MM, 15 * MM)])
    assert len(found) == 2 and sorted(found.component.tolist()) == [0, 1]
    np.testing.assert_allclose(found.tips[:, 0], [60 * MM, 50 * MM], atol=H)
    np.testing.assert_allclose(found.tips[:, 1], [-15 * MM, 15 * MM], atol=1.5 * H)
    assert found.lengths[0] > found.lengths[1]


def test_band_grown_both_ways_from_a_centre_crack_and_joined_bands():
    index, x = grid()
    soft = band(x, (10, 0), (70, 0))
    found = crack_tips(index, x, soft, H, EPS, seeds=[(30 * MM, 0.0), (50 * MM, 0.0)])
    assert len(found) == 2
    np.testing.assert_allclose(np.sort(found.tips[:, 0]), [10 * MM, 70 * MM], atol=H)
    np.testing.assert_allclose(found.lengths, 20 * MM, atol=2 * H)
    joined = crack_tips(index, x, soft, H, EPS, seeds=[(10 * MM, 0.0), (70 * MM, 0.0)])
    assert len(joined) == 0


def test_noise_and_empty_fields_give_no_tips():
    index, x = grid()
    blob = (np.abs(x[:, 0] - 30.5 * MM) < H) & (np.abs(x[:, 1] - 5.5 * MM) < H)
    assert blob.sum() == 4
    for soft in (blob, np.zeros(len(x), bool)):
        found = crack_tips(index, x, soft, H, EPS, seeds=[(30 * MM, 5 * MM)])
        assert len(found) == 0 and found.tips.shape == (0, 2) and found.lengths.shape == (0,)
    soft = band(x, (10, -15), (60, -15)) | blob
    found = crack_tips(index, x, soft, H, EPS, seeds=[(10 * MM, -15 * MM)])
    assert len(found) == 1


def test_rotated_band_still_gives_its_end():
    index, x = grid(xs=(0, 60), ys=(0, 60))
    a, b = arm((0, 0), 45, 10), arm((0, 0), 45, 60)
    soft = band(x, a, b)
    found = crack_tips(index, x, soft, H, EPS, seeds=[np.asarray(a) * MM])
    assert len(found) == 1
    assert np.linalg.norm(found.tips[0] - np.asarray(b) * MM) <= 1.5 * H
    assert found.lengths[0] == pytest.approx(50 * MM, abs=2 * H)


def test_node_order_does_not_matter():
    index, x = grid()
    soft, _ = y_band(x)
    perm = np.random.default_rng(0).permutation(len(x))
    ref = crack_tips(index, x, soft, H, EPS, seeds=[(10 * MM, 0.0)])
    got = crack_tips(index[perm], x[perm], soft[perm], H, EPS, seeds=[(10 * MM, 0.0)])
    np.testing.assert_allclose(np.sort(got.lengths), np.sort(ref.lengths))
    np.testing.assert_allclose(got.tips[np.lexsort(got.tips.T)], ref.tips[np.lexsort(ref.tips.T)])


def test_crack_speed_of_a_linear_growth():
    t = np.linspace(0.0, 2e-4, 21)
    np.testing.assert_allclose(crack_speed(t, 5e-3 + 300.0 * t), 300.0)
    t = np.array([0.0, 1e-5, 3e-5, 3.5e-5, 6e-5])          # uneven frames
    np.testing.assert_allclose(crack_speed(t, 5e-3 + 300.0 * t), 300.0)
    frames = [np.zeros(0), np.array([0.01]), np.array([0.02, 0.005])]  # ragged, longest per frame
    np.testing.assert_allclose(crack_speed([0.0, 1e-5, 2e-5], frames), [1e3, 1e3, 1e3])
    with pytest.raises(ValueError):
        crack_speed([0.0, 1.0], np.zeros(3))


def test_track_tips_keeps_ids_and_adds_one_at_a_branch():
    frames = [np.array([[30.0, 0.0]]), np.array([[34.0, 0.0]]),
              np.array([[38.0, 3.0], [37.0, -2.0]]), np.array([[42.0, 6.0], [41.0, -5.0]])]
    frames = [f * MM for f in frames]
    ids = [np.arange(1)]
    for prev, cur in zip(frames, frames[1:]):
        ids.append(track_tips(prev, cur, 8 * MM, ids[-1]))
    assert [i.tolist() for i in ids] == [[0], [0], [1, 0], [1, 0]]
    assert track_tips(frames[1], frames[1] + 50 * MM, 8 * MM).tolist() == [1]  # too far: new
    paths = crack_paths(frames, 8 * MM)
    assert sorted(paths) == [0, 1]
    np.testing.assert_array_equal(paths[0][0], [0, 1, 2, 3])
    np.testing.assert_allclose(paths[0][1][-1], [41 * MM, -5 * MM])
    np.testing.assert_array_equal(paths[1][0], [2, 3])


def test_paths_and_speed_of_a_growing_branching_band():
    index, x = grid()
    seed = (10 * MM, 0.0)
    frames = []
    for stem in (20, 30, 40):
        frames.append(crack_tips(index, x, band(x, (10, 0), (stem, 0)), H, EPS, seeds=[seed]))
    for reach in (10, 20):
        frames.append(crack_tips(index, x, y_band(x, reach=reach)[0], H, EPS, seeds=[seed]))
    assert [len(f) for f in frames] == [1, 1, 1, 2, 2]
    paths = crack_paths(frames, 15 * MM)
    assert sorted(paths) == [0, 1] and len(paths[0][0]) == 5 and len(paths[1][0]) == 2
    speed = crack_speed(np.arange(5) * 1e-5, frames)
    assert np.all(speed > 0) and speed[1] == pytest.approx(1e3, rel=0.05)


def test_tracker_answers_a_repeated_zone_as_a_fresh_search_would():
    """Issue 19, item 1: ``CrackTracker`` skips the search on a frame whose softening zone
    equals the last frame's; tips, ids and lengths equal a tracker that searches every frame."""
    from types import SimpleNamespace

    from pdjax.dynamics.cracks import CrackTracker
    index, x = grid()
    scene = SimpleNamespace(meta={"h": H, "horizon": EPS, "origin": tuple(x.min(axis=0) - H / 2),
                                  "seeds": [(10 * MM, 0.0)]}, positions=x)
    zones = [np.zeros(len(x), bool)] * 2 + [band(x, (10, 0), (30, 0))] * 3 + [y_band(x, reach=10)[0]] * 2 \
        + [y_band(x, reach=20)[0], band(x, (10, 0), (30, 0)), np.zeros(len(x), bool)]
    fast, slow = CrackTracker(scene), CrackTracker(scene)
    searched = []
    search = fast._search
    fast._search = lambda soft: searched.append(1) or search(soft)
    for zone in zones:
        a, b = fast(zone.copy()), slow._search(zone.copy())
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        assert a[2] == b[2]
    assert len(searched) == 6 and fast.next_id == slow.next_id >= 2
