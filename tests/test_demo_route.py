"""The scripted pick-and-place route, driven in-process: what the camera sees along it."""

from __future__ import annotations

from services.demo.runner import preview
from services.demo.scenario import builtin


def test_pick_and_place_route_gives_the_papers_visibility_segments() -> None:
    scenario = builtin.get("pick-and-place")
    views = preview.visibility(scenario, seed=0)
    # Collapse the transient double views: a stretch is what stays in view between them.
    seen = [v.objects for v in views[:-1]]
    doubles = preview.double_views(views)
    # The paper's three moments with two boxes in view (start, twice in the centre), each
    # under 1.5 s, and the blue pair at the very end once blue-1 is let go beside blue-2.
    assert [d[2] for d in doubles] == [
        ("blue-2", "red-1"),
        ("blue-1", "red-2"),
        ("blue-1", "red-1"),
        ("blue-1", "blue-2"),
    ]
    assert all(end - start < 1.5 for start, end, _ in doubles[:3])
    assert doubles[-1][1] == views[-1].t  # the final pair lasts to the end
    # Without the double views: the paper's seven segments of Fig. 1d, where the drop of
    # red-1 shows red-1 alone for a moment (it hides red-2) before the robot turns away.
    single = [s for s in seen if len(s) <= 1]
    assert single == [
        ("red-1",),  # approach and take red
        (),  # carry, none seen
        ("red-2",),  # approach the other red and drop
        ("red-1",),  # red-1 let go: it hides red-2 ...
        (),  # ... and the robot turns away at once: none
        ("blue-1",),  # approach and take blue
        (),  # none
        ("blue-2",),  # approach the other blue and drop
    ]
    # red-1 alone after the drop is brief: it vanishes within the fusion tolerance (4 s).
    let_go = next(i for i, v in enumerate(views) if v.objects == ("red-1",) and v.t > 10)
    assert views[let_go + 1].t - views[let_go].t < 4.0
    # Each double view in the centre starts at one tick for both boxes (no lone first box).
    for start, _, _ in doubles[1:3]:
        before = next(v for v in reversed(views) if v.t < start)
        assert before.objects == ()
