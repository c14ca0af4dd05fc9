"""The map: walls, boxes, the robot and its paths; click or press Enter to add a waypoint."""

from __future__ import annotations

import textwrap
from typing import ClassVar

from rich.segment import Segment
from rich.style import Style
from textual import events
from textual.binding import Binding, BindingType
from textual.reactive import reactive
from textual.strip import Strip
from textual.widget import Widget

from protocol.messages import RobotState, WorldMap
from tui.geometry import CellFrame, Track
from tui.mapdraw import (
    BoundaryMark,
    Canvas,
    box_at,
    paint_boundaries,
    paint_boxes,
    paint_path,
    paint_robot,
    paint_waypoints,
    paint_world,
)
from tui.messages import BoxPicked, PickRefused, WaypointPicked

STYLES: dict[str, Style] = {
    "outside": Style(),
    "floor": Style(bgcolor="grey11"),
    "wall": Style(color="grey70", bgcolor="grey11"),
    "obstacle": Style(color="dark_goldenrod", bgcolor="grey11", bold=True),
    "box-red": Style(color="red1", bgcolor="grey11", bold=True),
    "box-blue": Style(color="dodger_blue1", bgcolor="grey11", bold=True),
    "box": Style(color="magenta", bgcolor="grey11", bold=True),
    "driven": Style(color="grey50", bgcolor="grey11"),
    "planned": Style(color="green3", bgcolor="grey11"),
    "waypoint": Style(color="magenta1", bgcolor="grey11", bold=True),
    "boundary": Style(color="black", bgcolor="yellow1", bold=True),
    "label": Style(color="yellow1", bgcolor="grey11", italic=True),
    "cursor": Style(color="black", bgcolor="cyan1"),
    "robot": Style(color="white", bgcolor="blue", bold=True),
}

BOX_COLORS = {"red": "red3", "blue": "blue3"}


class MapView(Widget, can_focus=True):
    """The robot's world in cells. Reactive fields repaint it; the app feeds them."""

    DEFAULT_CSS = """
    MapView { height: 1fr; min-height: 5; }
    """

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("up", "move(0, -1)", "Cursor", show=False),
        Binding("down", "move(0, 1)", "Cursor", show=False),
        Binding("left", "move(-1, 0)", "Cursor", show=False),
        Binding("right", "move(1, 0)", "Cursor", show=False),
        Binding("shift+up", "move(0, -4)", show=False),
        Binding("shift+down", "move(0, 4)", show=False),
        Binding("shift+left", "move(-4, 0)", show=False),
        Binding("shift+right", "move(4, 0)", show=False),
        Binding("enter", "pick", "Waypoint at cursor", show=False),
    ]

    world: reactive[WorldMap | None] = reactive(None, always_update=True)
    #: No repaint of its own: a state that changes nothing drawn (20 a second, also idle)
    #: must not repaint the map; :meth:`watch_state` repaints when something drawn changed.
    state: reactive[RobotState | None] = reactive(None, repaint=False)
    cursor: reactive[tuple[int, int] | None] = reactive(None)
    waiting: reactive[str] = reactive("Waiting for the robot's map...")
    #: Whether each boundary's number carries the behavior of the segment it closed.
    show_labels: reactive[bool] = reactive(False)

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.track = Track()
        self.track_from = 0.0
        self.marks: list[BoundaryMark] = []
        #: boundary index -> behavior of the segment it closed (the demo being drawn).
        self.labels: dict[int, str] = {}
        self.keyboard = False  # the cursor shows once the arrow keys are used
        self._static: tuple[tuple[int, int, int], Canvas] | None = None
        self._strips: list[Strip] | None = None
        self._drawn: tuple[object, ...] | None = None  # what the last state put on the map

    # --- feeding ------------------------------------------------------------------------

    def add_poses(self, poses: list[tuple[float, float, float]]) -> None:
        """Extend the driven path with poses ``(t, x, y)`` (they repaint with the state)."""
        for t, x, y in poses:
            self.track.add(t, x, y)

    def restart_path(self, t: float) -> None:
        """Draw the driven path, and boundary marks, from sim time ``t`` on (a new demo)."""
        self.track_from = t
        self.marks.clear()
        self.labels.clear()
        self._invalidate()

    def set_label(self, index: int, name: str) -> None:
        """Name the behavior of segment ``index`` (drawn beside boundary ``index``)."""
        if self.labels.get(index) != name:
            self.labels[index] = name
            if self.show_labels:
                self._invalidate()

    def mark_boundary(self, index: int, t: float) -> bool:
        """Place boundary ``index`` where the robot was at ``t``; False if that is unknown."""
        where = self.track.at(t)
        if where is None:
            return False
        self.marks.append(BoundaryMark(index, *where))
        self._invalidate()
        return True

    @property
    def frame(self) -> CellFrame | None:
        """The current world-to-cell mapping (``None`` before the map arrived)."""
        if self.world is None:
            return None
        return CellFrame.fit(self.world.bounds, self.size.width, self.size.height)

    def canvas(self) -> Canvas | None:
        """Everything drawn, as cells (``None`` before the map arrived)."""
        frame, world = self.frame, self.world
        if frame is None or world is None:
            return None
        key = (id(world), frame.width, frame.height)
        if self._static is None or self._static[0] != key:
            self._static = (key, paint_world(frame, world))
        canvas = Canvas(frame.width, frame.height, (" ", "outside"))
        canvas.rows = [list(row) for row in self._static[1].rows]
        state = self.state
        holding = state.gripper.holding if state is not None else None
        paint_path(canvas, frame, self.track.since(self.track_from), "·", "driven")
        if state is not None:
            planned = [(p.x, p.y) for p in state.path]
            if planned:
                planned.insert(0, (state.pose.x, state.pose.y))
            paint_path(canvas, frame, planned, "•", "planned")
            paint_waypoints(canvas, frame, state.waypoints)
        # Over the paths: a box and its tag stay readable where the robot drove.
        paint_boxes(canvas, frame, world, hidden=[holding] if holding else [])
        paint_boundaries(canvas, frame, self.marks, self.labels if self.show_labels else None)
        if self.cursor is not None and self.has_focus and self.keyboard:
            col, row = self.cursor
            glyph = canvas.rows[row][col][0] if frame.contains_cell(col, row) else " "
            canvas.put(col, row, glyph if glyph.strip() else "×", "cursor")
        if state is not None:
            paint_robot(canvas, frame, state)
        return canvas

    # --- drawing ------------------------------------------------------------------------

    def _invalidate(self) -> None:
        self._strips = None
        self.refresh()

    def watch_world(self) -> None:
        self._static = None
        self._invalidate()

    def watch_state(self, state: RobotState | None) -> None:
        # A state arrives 20 times a second, also while the robot stands still: repaint
        # only when something drawn changed (the console shares its CPU with the stack).
        drawn = _drawn_of(state)
        if drawn != self._drawn:
            self._drawn = drawn
            self._invalidate()

    def watch_cursor(self) -> None:
        self._invalidate()

    def watch_waiting(self) -> None:
        self._invalidate()

    def watch_show_labels(self) -> None:
        self._invalidate()

    def on_resize(self) -> None:
        self._invalidate()

    def on_focus(self) -> None:
        self._invalidate()

    def on_blur(self) -> None:
        self._invalidate()

    def render_line(self, y: int) -> Strip:
        """One row of the map, built once per repaint and cut into rows."""
        if self._strips is None or len(self._strips) != self.size.height:
            self._strips = self._build_strips()
        if 0 <= y < len(self._strips):
            return self._strips[y]
        return Strip.blank(self.size.width, self.rich_style)

    def _build_strips(self) -> list[Strip]:
        width, height = self.size.width, self.size.height
        base = self.rich_style
        canvas = self.canvas()
        if canvas is None:
            wrapped = [w for part in self.waiting.splitlines() for w in textwrap.wrap(part, width)]
            lines = [""] * height
            top = max(0, (height - len(wrapped)) // 2)
            for i, line in enumerate(wrapped[: height - top]):
                lines[top + i] = line.center(width)
            return [Strip([Segment(line.ljust(width)[:width], base)], width) for line in lines]
        robot_style = STYLES["robot"]
        if self.state is not None and self.state.gripper.holding:
            color = self._held_color(self.state.gripper.holding)
            robot_style = robot_style + Style(bgcolor=color)
        strips = []
        for row in canvas.rows:
            segments: list[Segment] = []
            run, run_layer = "", ""
            for glyph, layer in row:
                if layer != run_layer and run:
                    segments.append(Segment(run, base + self._style(run_layer, robot_style)))
                    run = ""
                run += glyph
                run_layer = layer
            if run:
                segments.append(Segment(run, base + self._style(run_layer, robot_style)))
            strips.append(Strip(segments, width))
        return strips

    @staticmethod
    def _style(layer: str, robot_style: Style) -> Style:
        return robot_style if layer == "robot" else STYLES[layer]

    def _held_color(self, object_id: str) -> str:
        world = self.world
        for box in world.objects if world is not None else []:
            if box.object_id == object_id:
                return BOX_COLORS.get(box.color, "magenta")
        return "magenta"

    # --- picking waypoints ---------------------------------------------------------------

    def on_click(self, event: events.Click) -> None:
        """A click on the map picks a waypoint there."""
        offset = event.get_content_offset(self)
        if offset is None:
            return  # on the border
        self.keyboard = False
        self.cursor = (offset.x, offset.y)
        self._pick(offset.x, offset.y)

    def on_mouse_move(self, event: events.MouseMove) -> None:
        """Show the world coordinates under the mouse in the border."""
        frame, offset = self.frame, event.get_content_offset(self)
        if frame is None or offset is None:
            return
        point = frame.point(offset.x, offset.y)
        self.border_subtitle = f"x {point.x:.1f}  y {point.y:.1f}" if frame.in_bounds(point) else ""

    def action_move(self, dx: int, dy: int) -> None:
        """Move the keyboard cursor (it starts on the robot)."""
        frame = self.frame
        if frame is None:
            return
        if self.cursor is None:
            state = self.state
            start = frame.cell(state.pose.x, state.pose.y) if state else (0, 0)
            self.cursor = start
        self.keyboard = True
        col, row = self.cursor
        col = min(max(col + dx, 0), frame.width - 1)
        row = min(max(row + dy, 0), frame.height - 1)
        self.cursor = (col, row)
        point = frame.point(col, row)
        self.border_subtitle = f"x {point.x:.1f}  y {point.y:.1f}  Enter: go"

    def action_pick(self) -> None:
        """Add a waypoint at the keyboard cursor."""
        if self.cursor is None:
            self.post_message(PickRefused("move the cursor with the arrow keys first"))
            return
        self._pick(*self.cursor)

    def _pick(self, col: int, row: int) -> None:
        frame = self.frame
        if frame is None:
            self.post_message(PickRefused("the map is not loaded yet: waiting for the robot"))
            return
        world, state = self.world, self.state
        held = [state.gripper.holding] if state is not None and state.gripper.holding else []
        if world is not None and (box := box_at(frame, world, col, row, hidden=held)):
            self.post_message(BoxPicked(box))  # take it, or put the held one beside it
            return
        point = frame.point(col, row)
        if not frame.in_bounds(point):
            b = frame.bounds
            self.post_message(
                PickRefused(
                    f"({point.x:.1f}, {point.y:.1f}) is outside the map: x must be within "
                    f"{b.xmin:g}..{b.xmax:g} and y within {b.ymin:g}..{b.ymax:g}"
                )
            )
            return
        self.post_message(WaypointPicked(point))


def _drawn_of(state: RobotState | None) -> tuple[object, ...] | None:
    """What of ``state`` the map draws: the pose, the plan, the waypoints, the held box."""
    if state is None:
        return None
    pose = state.pose
    return (pose.x, pose.y, pose.theta, state.path, state.waypoints, state.gripper.holding)
