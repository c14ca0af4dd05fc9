"""The mirror's default Rerun layout: per robot, the 2-D map beside its feature series.

One robot fills the viewport: the map (walls, obstacles, boxes, path, plan, boundary
squares, scan, detections; world y-up) on the left; on the right the salient features'
time series, one panel per family and range (``wall.*`` together, ``object.*`` together:
values, candidate markers and boundary markers; the y axis spans the announced range;
no legend over the data: the title names the members in order), the gripper, and the
text log of demonstration, boundary and behavior-label events.
Several robots get one tab each. The path shows everything from the current
demonstration's start up to the time cursor (each demonstration's path starts clean),
so scrubbing back replays how it was driven.
"""

from __future__ import annotations

from collections.abc import Mapping

import rerun.blueprint as rrb

from protocol.messages import FeatureSpec
from services.mirror.paths import TIMELINE, RobotPaths

#: Light background so the black boundary squares read as in the paper's Figure 1.
MAP_BACKGROUND = (235, 235, 235)


def feature_groups(
    features: Mapping[str, FeatureSpec | None],
) -> list[tuple[str, list[str], FeatureSpec | None]]:
    """The features in panels: one per family (``wall``, ``object``, ...) and unit/range,
    in the order of their first member, so 10 features make 5 legible panels, not 10."""
    groups: dict[tuple[object, ...], tuple[str, list[str], FeatureSpec | None]] = {}
    for name, spec in features.items():
        family = name.split(".", 1)[0] if "." in name else name
        key: tuple[object, ...] = (
            (family, spec.unit, spec.low, spec.high) if spec is not None else (name,)
        )
        if key in groups:
            groups[key][1].append(name)
        else:
            groups[key] = (family, [name], spec)
    return list(groups.values())


def _feature_view(
    paths: RobotPaths, family: str, names: list[str], spec: FeatureSpec | None
) -> rrb.TimeSeriesView:
    axis = None
    if spec is not None:
        margin = 0.05 * (spec.high - spec.low)
        axis = rrb.ScalarAxis(range=(spec.low - margin, spec.high + margin))
    short = [n.split(".", 1)[1] if n.startswith(family + ".") else n for n in names]
    title = names[0] if len(names) == 1 else f"{family}.* ({', '.join(short)})"
    if spec is not None and spec.unit:
        title += f" [{spec.unit}]"
    contents = []
    for name in names:
        contents += [paths.feature(name), paths.candidates(name), paths.boundary_marks(name)]
    return rrb.TimeSeriesView(
        name=title,
        origin=paths.root,
        contents=contents,
        axis_y=axis,
        plot_legend=rrb.PlotLegend(visible=False),  # a legend covered a third of the plot
    )


def robot_layout(
    robot: str, features: Mapping[str, FeatureSpec | None], path_from: float | None = None
) -> rrb.Horizontal:
    """Map on the left; feature series, gripper and event log on the right. The path is
    drawn from ``path_from`` (the current demonstration's start) on, if given."""
    paths = RobotPaths(robot)
    start = (
        rrb.TimeRangeBoundary.infinite()
        if path_from is None
        else rrb.TimeRangeBoundary.absolute(seconds=path_from)
    )
    map_view = rrb.Spatial2DView(
        name=f"{robot}: map, path and boundaries",
        origin=paths.root,
        contents=[
            paths.map + "/**",
            paths.path,
            paths.plan,
            paths.waypoints,
            paths.robot_pose,
            paths.boundaries,
            paths.scan,
            paths.detections,
        ],
        background=MAP_BACKGROUND,
        overrides={
            paths.path: rrb.VisibleTimeRanges(
                timeline=TIMELINE,
                start=start,
                end=rrb.TimeRangeBoundary.cursor_relative(),
            )
        },
    )
    series = [_feature_view(paths, *group) for group in feature_groups(features)]
    gripper = rrb.TimeSeriesView(
        name=f"{robot}: gripper (1 = open / raised)",
        origin=paths.root,
        contents=[paths.gripper_open, paths.gripper_raised],
        axis_y=rrb.ScalarAxis(range=(-0.1, 1.1)),
        plot_legend=rrb.PlotLegend(visible=False),
    )
    events = rrb.TextLogView(
        name=f"{robot}: events and behaviors",
        origin=paths.root,
        contents=[paths.events, paths.labels, paths.gripper_state],
    )
    right = rrb.Vertical(*series, gripper, events, row_shares=[3.0] * len(series) + [1.5, 3.0])
    return rrb.Horizontal(map_view, right, column_shares=[3.0, 2.0], name=robot)


def build_blueprint(
    robots: Mapping[str, Mapping[str, FeatureSpec | None]],
    path_from: Mapping[str, float] | None = None,
) -> rrb.Blueprint:
    """The whole layout for ``{robot: {feature: spec}}``; one tab per robot when several;
    ``path_from``: each robot's current demonstration's start (its path is drawn from it)."""
    starts = path_from or {}
    layouts = [
        robot_layout(robot, features, starts.get(robot))
        for robot, features in sorted(robots.items())
    ]
    if not layouts:
        root: rrb.Container | rrb.View = rrb.TextLogView(name="waiting for a robot")
    elif len(layouts) == 1:
        root = layouts[0]
    else:
        root = rrb.Tabs(*layouts)
    return rrb.Blueprint(root, rrb.TimePanel(timeline=TIMELINE), collapse_panels=False)
