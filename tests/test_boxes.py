import numpy as np
import pytest

from radt import boxes as B


def test_contains_faces_inclusive_and_many_boxes():
    box = np.array([[0, 0, 1, 1], [2, 2, 3, 3]], np.float32)  # two 2-d boxes
    pts = np.array([[0, 0], [1, 1], [0.5, 1.0], [1.0001, 0.5], [2.5, 3], [-1, -1]], np.float32)
    got = B.contains(box, pts)
    assert got.shape == (6, 2)
    np.testing.assert_array_equal(got[:, 0], [True, True, True, False, False, False])
    np.testing.assert_array_equal(got[:, 1], [False, False, False, False, True, False])
    np.testing.assert_array_equal(B.inside_any(box, pts), [1, 1, 1, 0, 1, 0])


def test_contains_broadcasts_over_batch_time_boxes():
    rng = np.random.default_rng(0)
    boxes = np.sort(rng.uniform(-1, 1, (4, 3, 2, 2)), axis=2).transpose(0, 1, 3, 2).reshape(4, 3, 4)
    states = rng.uniform(-1, 1, (4, 7, 2)).astype(np.float32)
    got = B.contains(boxes[:, None], states)  # (4, 7, 3)
    assert got.shape == (4, 7, 3)
    for b in range(4):
        for t in range(7):
            for j in range(3):
                lo, hi = boxes[b, j, :2], boxes[b, j, 2:]
                assert got[b, t, j] == bool(np.all((states[b, t] >= lo) & (states[b, t] <= hi)))


def test_box_mask_hides_padding():
    box = np.array([[0, 0, 1, 1], [0, 0, 1, 1]], np.float32)
    assert B.contains(box, np.array([0.5, 0.5], np.float32), np.array([True, False])).tolist() == [True, False]


def test_from_centroid_free_dims_take_state_bounds():
    low, high = np.array([-1, -2, -3], np.float32), np.array([1, 2, 3], np.float32)
    box = B.from_centroid([0.2, 0.1], 0.4, low, high, box_dims=(0, 1))
    np.testing.assert_allclose(box, [0.0, -0.1, -3, 0.4, 0.3, 3], atol=1e-6)
    # per-dimension width and one width per box
    box = B.from_centroid([[0, 0], [1, 1]], [0.2, 0.4], low, high, box_dims=(0, 1))
    np.testing.assert_allclose(B.widths(box)[:, :2], [[0.2, 0.2], [0.4, 0.4]], atol=1e-6)
    assert np.all(np.isfinite(box))


@pytest.mark.parametrize(
    "bad, msg",
    [
        ([0, 0, 1], "2\\*d = 4"),
        ([0, np.nan, 1, 1], "finite"),
        ([0, 0, np.inf, 1], "finite"),
        ([1, 0, 0, 1], "lower bound 1.0 > upper bound 0.0 in dimension 0"),
    ],
)
def test_validate_names_the_problem(bad, msg):
    with pytest.raises(B.BoxError, match=msg):
        B.validate(bad, 2)


def test_validate_names_the_box_index():
    with pytest.raises(B.BoxError, match=r"avoid_boxes\[1\]"):
        B.validate([[0, 0, 1, 1], [0, 2, 1, 1]], 2)


def test_negative_width_rejected():
    with pytest.raises(B.BoxError, match="width"):
        B.from_centroid([0, 0], -0.1, np.zeros(2) - 1, np.ones(2))


def test_from_state_margin():
    b = B.from_state(np.array([0, 1, 0], np.float32))
    np.testing.assert_allclose(b, [-0.001, 0.999, -0.001, 0.001, 1.001, 0.001], atol=1e-7)
    assert B.inside_any(b[None], np.array([0, 1, 0], np.float32))
    assert not B.inside_any(b[None], np.array([0, 1, 1], np.float32))
