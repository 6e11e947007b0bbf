"""The time left of a run (core/progress.py), on a clock the test moves by hand."""
from terrain_skeleton.core.progress import TimeLeft


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_time_left_follows_the_vertices_not_the_levels():
    clock = Clock()
    left = TimeLeft(levels=4, vertices=1000, clock=clock)
    assert left.left() is None                       # nothing done: no rate yet
    clock.now += 2.0
    left.update(1, 100)                              # one small level: 50 vertices/s
    assert left.rate == 50.0
    assert left.left() == 18.0                       # 900 vertices left at 50/s (not 3 levels x 2 s)
    assert left.line() == "levels 1/4, 100 vertices, 50 vertices/s, about 18 s left"
    clock.now += 8.0
    left.update(3, 400)                              # 500 in 10 s
    assert left.line() == "levels 3/4, 500 vertices, 50 vertices/s, about 10 s left"
    clock.now += 10.0
    left.update(4, 500)
    assert left.left() == 0.0 and left.line() == "levels 4/4, 1,000 vertices, 50 vertices/s"


def test_long_runs_say_minutes_and_hours():
    clock = Clock()
    left = TimeLeft(levels=10, vertices=1_000_000, clock=clock)
    clock.now += 10.0
    left.update(1, 5_000)                            # 500/s: 995,000 left = 1990 s
    assert left.line().endswith("about 33 min 10 s left")
    left = TimeLeft(levels=10, vertices=10_000_000, clock=clock)
    clock.now += 10.0
    left.update(1, 1_000)                            # 100/s: 9,999,000 left = 99,990 s
    assert left.line().endswith("about 27 h 46 min left")
