"""Where structure lines begin (SPEC §18, core/structure/heads.py): the band vertices' area split
among their lower neighbours by slope, on hand-checked cases."""
import numpy as np
import pytest

from terrain_skeleton.core.structure.heads import head_area, split_area, split_steps, upslope_area
from terrain_skeleton.core.structure.network import network_lines


def test_split_area_of_a_diamond_by_hand():
    # 0 splits a quarter to 1 and three quarters to 2; both drain to 3; 4 stands apart
    h = np.array([3.0, 2.0, 2.0, 1.0, 5.0])
    src = np.array([0, 0, 1, 2])
    dst = np.array([1, 2, 3, 3])
    w = np.array([0.25, 0.75, 1.0, 1.0])
    a = split_area(h, np.array([4.0, 1.0, 2.0, 0.5, 7.0]), src, dst, w)
    assert a == pytest.approx([4.0, 1.0 + 1.0, 2.0 + 3.0, 0.5 + 2.0 + 5.0, 7.0])


def test_split_area_in_any_node_order():
    # the same chain 2 -> 0 -> 1 with its nodes numbered against the flow: the order by height
    # makes the system triangular, not the ids
    h = np.array([2.0, 1.0, 3.0])
    a = split_area(h, np.ones(3), np.array([2, 0]), np.array([0, 1]), np.ones(2))
    assert a == pytest.approx([2.0, 3.0, 1.0])


def test_split_area_leaves_out_a_step_that_does_not_fall():
    h = np.array([1.0, 1.0])
    assert split_area(h, np.ones(2), np.array([0]), np.array([1]), np.ones(1)) == pytest.approx([1.0, 1.0])


def test_split_steps_by_slope_among_lower_gabriel_candidates():
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [2.0, 0.0], [-1.0, 0.0], [0.0, -1.0]])
    h = np.array([2.0, 1.0, -2.0, -10.0, 5.0, 0.0])
    # node 0's candidates: 1 (slope 1), 2 (slope 4), 3 (behind 1: not Gabriel), 4 (higher)
    cand = np.full((6, 4), -1)
    cand[0] = [1, 2, 3, 4]
    cand[5] = [1, 2, 3, -1]
    target = np.array([2, -1, -1, -1, -1, 3])
    split = np.array([True, False, False, False, False, False])
    src, dst, w = split_steps(xy, h, cand, target, split)
    got = {(int(s), int(d)): float(x) for s, d, x in zip(src, dst, w)}
    # shares as the slopes squared (1 and 16); node 5 is a contour vertex: its strip goes
    # along its own step alone
    assert got == pytest.approx({(0, 1): 1 / 17, (0, 2): 16 / 17, (5, 3): 1.0})


@pytest.mark.parametrize("scale", [1e160, 1e300])
def test_split_steps_shares_do_not_overflow(scale):
    """Heights far beyond the distances (hostile input): the slopes squared overflow, the
    shares must not (the same 1/17 and 16/17 as at a plain scale, no NaN)."""
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [2.0, 0.0], [-1.0, 0.0], [0.0, -1.0]])
    h = np.array([2.0, 1.0, -2.0, -10.0, 5.0, 0.0]) * scale
    cand = np.full((6, 4), -1)
    cand[0] = [1, 2, 3, 4]
    target = np.array([2, -1, -1, -1, -1, 3])
    split = np.array([True, False, False, False, False, False])
    with np.errstate(all="raise"):
        src, dst, w = split_steps(xy, h, cand, target, split)
    got = {(int(s), int(d)): float(x) for s, d, x in zip(src, dst, w)}
    assert got == pytest.approx({(0, 1): 1 / 17, (0, 2): 16 / 17, (5, 3): 1.0})


def test_head_area_grows_down_the_forest_only():
    # contour vertex 5 drains to band vertex 0, which splits over two branches 1 -> 3 and
    # 2 -> 3 (equal slopes); after the spills the forest runs 5 -> 0 -> 2 -> 3 -> 4. Each
    # contour vertex's strip enters at the node below it: 5's (2) at 0, 1's and 2's at 3, 3's
    # at 4; 4 (a sink) keeps its own. The head area at 1 is its split share, at 2 the larger
    # of its share and 0's, at 3 and 4 the whole
    xy = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, -1.0], [2.0, 0.0], [3.0, 0.0], [-1.0, 0.0]])
    h = np.array([3.0, 2.0, 2.0, 1.0, 0.0, 4.0])
    cand = np.array([[1, 2], [3, -1], [3, -1], [4, -1], [-1, -1], [0, -1]])
    contour = np.array([False, True, True, True, True, True])
    steepest = np.array([2, 3, 3, 4, -1, 0])
    a = head_area(xy, h, np.array([0.0, 1.0, 1.0, 1.0, 1.0, 2.0]), cand, steepest, contour, steepest,
                  min_area=100.0)
    assert a == pytest.approx([2.0, 1.0, 2.0, 4.0, 6.0, 0.0])


def test_head_area_is_the_ground_upslope_of_each_node():
    # a chain straight down a plane across four contours 10 apart, a contour vertex every
    # 1 m along each: a vertex stands for the 10 m² of ground below it, which drain on to the
    # next contour. Upslope of the k-th vertex lie the strips of the k above it (its own lies
    # below it), so a line begins at the first vertex with at least min_area of ground above
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [30.0, 0.0]])
    h = np.array([3.0, 2.0, 1.0, 0.0])
    steepest = np.array([1, 2, 3, -1])
    cand = np.array([[1], [2], [3], [-1]])
    strip = np.full(4, 10.0)
    a = head_area(xy, h, strip, cand, steepest, np.ones(4, dtype=bool), steepest, min_area=20.0)
    assert a == pytest.approx([0.0, 10.0, 20.0, 40.0])     # (the last, a sink, keeps its own)
    assert upslope_area(strip, steepest) == pytest.approx([0.0, 10.0, 10.0, 20.0])
    lines = network_lines(steepest, a, 20.0)
    assert list(lines.nodes) == [2, 3]


def test_split_area_matches_a_dense_solve_on_a_random_graph():
    # steps from each node to a few lower ones at random, ids shuffled against the heights:
    # the areas must be those of numpy's dense solve of (I - W) a = area
    rng = np.random.default_rng(7)
    n = 60
    h = rng.permutation(n).astype(float)
    src, dst = [], []
    for i in range(n):
        lower = np.flatnonzero(h < h[i])
        for j in rng.choice(lower, size=min(3, len(lower)), replace=False):
            src.append(i)
            dst.append(j)
    src, dst = np.array(src), np.array(dst)
    w = rng.uniform(0.1, 1.0, len(src))
    w /= np.bincount(src, weights=w, minlength=n)[src]
    area = rng.uniform(1.0, 5.0, n)
    m = np.eye(n)
    np.subtract.at(m, (dst, src), w)
    assert split_area(h, area, src, dst, w) == pytest.approx(np.linalg.solve(m, area), rel=1e-12)
