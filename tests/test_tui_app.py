"""The console app over real Zenoh, driven by the Pilot, against a scripted test peer.

The peer plays the robot's, feature service's and segmenter's side of the protocol from
the test (it publishes what the test says and records the commands it gets), so each
console behaviour is checked in isolation. The real services are in test_tui_services.py.
"""

from __future__ import annotations

import asyncio
import itertools
import threading
import time
from collections.abc import Awaitable, Callable, Iterator
from typing import Any

import pytest
import zenoh
import zenoh.ext

from protocol import keys
from protocol.messages import (
    AnyCommand,
    Boundary,
    Bounds,
    CommandReply,
    DemoCommand,
    DemoStarted,
    DemoSummary,
    FeaturesCommand,
    FeatureSpec,
    GripperState,
    Obstacle,
    Point,
    Pose2D,
    RobotState,
    Segment,
    Wall,
    WaypointsCommand,
    WorldMap,
    decode,
    encode,
)
from protocol.session import JSON, ZenohOptions
from tui.app import ApprenticeConsole, create_app
from tui.capture import screen_text
from tui.config import ConsoleConfig
from tui.widgets.boundaries import BoundaryLog
from tui.widgets.map import MapView

WORLD = WorldMap(
    robot="r1",
    world="test-room",
    bounds=Bounds(xmin=0.0, ymin=0.0, xmax=8.0, ymax=4.0),
    start=Pose2D(x=1.0, y=2.0, theta=0.0),
    walls=[
        Wall(x1=0, y1=0, x2=8, y2=0),
        Wall(x1=8, y1=0, x2=8, y2=4),
        Wall(x1=8, y1=4, x2=0, y2=4),
        Wall(x1=0, y1=4, x2=0, y2=0),
    ],
    obstacles=[Obstacle(x=6.0, y=2.0, radius=0.4)],
)
SPECS = [
    FeatureSpec("wall.left", "m", 0.0, 2.5, "clearance on the left"),
    FeatureSpec("wall.right", "m", 0.0, 2.5, "clearance on the right"),
    FeatureSpec("robot.speed", "m/s", -1.2, 1.2, "forward speed"),
]


def state(t: float, x: float, y: float, **extra: Any) -> RobotState:
    return RobotState(
        robot="r1",
        t=t,
        pose=Pose2D(x=x, y=y, theta=0.0),
        v=0.0,
        omega=0.0,
        gripper=GripperState(),
        **extra,
    )


class ScriptedPeer:
    """The far side of the bus, scripted by a test: serves commands, publishes on demand."""

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session
        self.commands: list[Any] = []
        self.refuse: str | None = None  # when set, robot commands are refused with this
        self._declared: list[Any] = []
        miss = zenoh.ext.MissDetectionConfig(heartbeat=0.5, sporadic_heartbeat=None)

        def advanced(key: str) -> Any:
            pub = zenoh.ext.declare_advanced_publisher(
                session,
                key,
                encoding=JSON,
                cache=zenoh.ext.CacheConfig(max_samples=100),
                publisher_detection=True,
                sample_miss_detection=miss,
            )
            self._declared.append(pub)
            return pub

        self.specs = advanced(keys.feature_specs_key("r1"))
        self.boundaries = advanced(keys.boundaries_key("r1"))
        self.demo = advanced(keys.demo_key("r1"))
        # Blocking: a burst of states faster than the link must not drop the last one.
        self.state = session.declare_publisher(
            keys.state_key("r1"), encoding=JSON, congestion_control=zenoh.CongestionControl.BLOCK
        )
        self.frames = session.declare_publisher(keys.features_key("r1"), encoding=JSON)
        self._declared += [self.state, self.frames]

    def serve_robot(self) -> None:
        """Declare the robot's token, map and command queryables."""
        s = self.session
        self._declared.append(s.liveliness().declare_token(keys.alive_key("r1", "robot")))
        self._declared.append(s.declare_queryable(keys.map_key("r1"), self._on_map))
        for name in ("waypoints", "stop", "gripper"):
            self._declared.append(s.declare_queryable(keys.cmd_key("r1", name), self._on_cmd))

    def serve_features(self) -> None:
        """Declare the feature service's token and its two queryables."""
        s = self.session
        self._declared.append(s.liveliness().declare_token(keys.alive_key("r1", "features")))
        for name in ("demo", "features"):
            self._declared.append(s.declare_queryable(keys.cmd_key("r1", name), self._on_cmd))

    def _on_map(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, encode(WORLD), encoding=JSON)

    def _on_cmd(self, query: zenoh.Query) -> None:
        command = decode(query.payload.to_bytes(), AnyCommand)  # type: ignore[union-attr]
        self.commands.append(command)
        robot_command = not isinstance(command, DemoCommand | FeaturesCommand)
        if self.refuse is not None and robot_command:
            answer = CommandReply(accepted=False, reason=self.refuse)
            query.reply_err(encode(answer), encoding=JSON)
            return
        demo = "demo-7" if isinstance(command, DemoCommand) and command.action == "start" else None
        query.reply(query.key_expr, encode(CommandReply(accepted=True, demo=demo)), encoding=JSON)

    def publish(self, publisher: Any, message: Any) -> None:
        publisher.put(encode(message), encoding=JSON)

    def close(self) -> None:
        for entity in reversed(self._declared):
            entity.undeclare()


@pytest.fixture
def bus(peers: Callable[[], zenoh.Session]) -> Iterator[tuple[ScriptedPeer, zenoh.Session]]:
    """A scripted peer (the listener) and a session for the console."""
    peer = ScriptedPeer(peers())
    console_session = peers()
    try:
        yield peer, console_session
    finally:
        peer.close()


def run_app(
    session: zenoh.Session,
    script: Callable[[Any, ApprenticeConsole], Awaitable[None]],
    zenoh_options: ZenohOptions | None = None,
    size: tuple[int, int] = (80, 24),
    command_timeout: float = 2.0,
) -> None:
    """Run the console at 80x24 on ``session`` and drive it with ``script(pilot, app)``;
    ``zenoh_options`` are the flags the console says it joined with (for its hints)."""
    config = ConsoleConfig(
        robot="r1",
        command_timeout=command_timeout,
        map_retry=0.2,
        zenoh=zenoh_options or ZenohOptions(),
    )
    app = create_app(config, session)

    async def main() -> None:
        async with app.run_test(size=size) as pilot:
            await script(pilot, app)

    asyncio.run(main())


async def until(pilot: Any, predicate: Callable[[], Any], what: str, timeout: float = 10.0) -> Any:
    """Let the app run until ``predicate()`` is true (or fail naming ``what``)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        result = predicate()
        if result:
            return result
        await pilot.pause(0.05)
    raise AssertionError(f"timed out waiting for {what}\n{screen_text(pilot.app)}")


def message(app: ApprenticeConsole) -> str:
    return str(app.query_one("#message").message)  # type: ignore[attr-defined]


def test_initial_screen_at_80x24_says_what_is_missing(peers: Callable[[], zenoh.Session]) -> None:
    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        await until(pilot, lambda: "not running" in message(app), "the missing-robot notice")
        await pilot.pause(0.1)
        rows = screen_text(app).splitlines()
        assert len(rows) == 24 and all(len(row) <= 80 for row in rows)
        text = "\n".join(rows)
        assert rows[0].startswith(" r1 ") and "robot○" in rows[0] and "segmenter○" in rows[0]
        assert "Map · r1" in rows[1] and "Gripper" in rows[1]
        assert "Start everything with: apprentice up" in text and "--no-multicast" in text
        assert "Waiting for the feature service" in text
        assert "Start demonstration" in text and "Open" in text and "Lower" in text
        assert "Boundaries" in text and "Feature meters" in text
        assert "Go to" in rows[-1] and "Teach" in rows[-1] and "Help" in rows[-1]
        await pilot.press("c")  # a command with no robot: refused at once, clearly
        assert "robot service for 'r1' is not running" in message(app)
        await pilot.press("t")
        assert "features service for 'r1' is not running" in message(app)
        # Other processes can see the console on the bus.
        tokens = [str(r.ok.key_expr) for r in other.liveliness().get(keys.alive_key("r1", "*"))]  # type: ignore[union-attr]
        assert tokens == [keys.alive_key("r1", "console")]

    session = peers()
    other = peers()
    run_app(session, script)


def test_click_sends_a_waypoint_and_the_marker_follows_the_state(
    bus: tuple[ScriptedPeer, zenoh.Session],
) -> None:
    peer, session = bus
    peer.serve_robot()

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        map_view = app.query_one(MapView)
        frame = await until(pilot, lambda: map_view.frame, "the map")
        col, row = frame.cell(3.0, 1.0)
        await pilot.click(MapView, offset=(col + 1, row + 1))  # +1: the map's border
        await until(pilot, lambda: peer.commands, "the waypoint command")
        sent = peer.commands[0]
        assert isinstance(sent, WaypointsCommand) and sent.action == "append"
        assert sent.points[0] == frame.point(col, row)
        assert abs(sent.points[0].x - 3.0) <= frame.scale
        await until(pilot, lambda: "accepted" in message(app), "the accepted reply")
        for i in range(5):
            target = sent.points[0]
            peer.publish(
                peer.state,
                state(0.1 * i, 1.0 + (target.x - 1.0) * i / 4, 2.0 + (target.y - 2.0) * i / 4),
            )
        await until(pilot, lambda: map_view.state and map_view.state.t == pytest.approx(0.4), "s")
        await pilot.pause(0.1)
        canvas = map_view.canvas()
        assert canvas is not None and canvas.rows[row][col] == ("→", "robot")
        assert "t 0.4 s" in screen_text(app).splitlines()[0]

    run_app(session, script)


def test_bad_input_gets_a_clear_message_and_the_console_keeps_working(
    bus: tuple[ScriptedPeer, zenoh.Session],
) -> None:
    peer, session = bus
    peer.serve_robot()

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        map_view = app.query_one(MapView)
        frame = await until(pilot, lambda: map_view.frame, "the map")
        # The map (8 x 4 m) is wider than tall: the rows above it are outside the world.
        assert frame.row0 > 1
        await pilot.click(MapView, offset=(5, 1))
        assert "outside the map" in message(app) and not peer.commands
        await pilot.press("g")
        await pilot.press(*"abc", "enter")
        dialog = screen_text(app)
        assert "expected two numbers 'x y'" in dialog and "Go to (metres)" in dialog
        await pilot.press("ctrl+a", "ctrl+k", *"100 1", "enter")
        assert "outside the map: x must be within 0..8" in screen_text(app)
        await pilot.press("escape")
        assert not peer.commands
        peer.refuse = "(6.0, 2.0) is inside an obstacle"
        await pilot.press("g", *"6 2", "enter")
        await until(pilot, lambda: "refused" in message(app), "the refusal")
        assert "inside an obstacle" in message(app)
        assert isinstance(peer.commands[-1], WaypointsCommand)
        assert peer.commands[-1].points == [Point(x=6.0, y=2.0)]
        peer.refuse = None
        await pilot.press("o")  # and it keeps working
        await until(pilot, lambda: "gripper open: accepted" in message(app), "gripper reply")

    run_app(session, script)


def test_boundaries_from_history_and_live_are_logged_once_then_summarised(
    bus: tuple[ScriptedPeer, zenoh.Session],
) -> None:
    peer, session = bus

    def boundary(index: int) -> Boundary:
        return Boundary(
            robot="r1",
            demo="demo-7",
            index=index,
            t=2.0 * index,
            features=["wall.left", "wall.right"],
            candidates=[],
            score=0.9,
            quorum=2,
        )

    peer.publish(peer.demo, DemoStarted(robot="r1", demo="demo-7", t=0.0, rate=10, features=SPECS))
    for index in (1, 2, 3):  # before the console exists: only the history cache has them
        peer.publish(peer.boundaries, boundary(index))

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        log = app.query_one(BoundaryLog)
        await until(pilot, lambda: len(log.ledger) >= 4, "the history")  # started + 3
        # No robot here: let its notice come first, so it cannot cover the summary's line.
        await until(pilot, lambda: "not running" in message(app), "the missing-robot notice")
        assert app.recording == "demo-7"
        peer.publish(peer.boundaries, boundary(2))  # a duplicate
        peer.publish(peer.boundaries, boundary(4))
        await until(pilot, lambda: ("r1", "demo-7", "boundary 4") in log.ledger, "live")
        summary = DemoSummary(
            robot="r1",
            demo="demo-7",
            t_start=0.0,
            t_end=9.0,
            boundaries=[boundary(i) for i in (1, 2, 3, 4)],
            segments=[Segment(index=i, t_start=2.0 * (i - 1), t_end=2.0 * i) for i in range(1, 6)],
        )
        peer.publish(peer.demo, summary)
        await until(pilot, lambda: log.summarised, "the summary")
        numbered = [line for line in log.entries if line.startswith("#")]
        assert [line.split()[0] for line in numbered] == ["#1", "#2", "#3", "#4"]
        assert numbered[3] == "#4 8.0s wall.left wall.right"
        assert "4 boundaries, 5 segments" in log.entries[-1]
        assert "boundaries, 5 segments" in message(app)

    run_app(session, script)


def test_high_rate_state_collapses_to_the_latest_and_keeps_every_pose(
    bus: tuple[ScriptedPeer, zenoh.Session],
) -> None:
    peer, session = bus
    peer.serve_robot()
    n = 400

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        map_view = app.query_one(MapView)
        await until(pilot, lambda: map_view.frame, "the map")
        await until(pilot, lambda: "robot" in app.services, "the robot's token")

        def feed() -> None:
            for i in range(n + 1):
                peer.publish(peer.state, state(0.05 * i, 0.5 + 7.0 * i / n, 2.0))

        # Publish from another thread, as fast as Zenoh takes them (far above 10 Hz).
        feeder = threading.Thread(target=feed)
        feeder.start()
        await until(pilot, lambda: not feeder.is_alive(), "the feeder")
        feeder.join()
        last = 0.05 * n
        await until(
            pilot, lambda: map_view.state and map_view.state.t == pytest.approx(last), "last"
        )
        # Not every state was drawn, but the driven path has poses all along the way.
        xs = [x for x, _ in map_view.track.since(0.0)]
        assert xs[0] == pytest.approx(0.5) and xs[-1] == pytest.approx(7.5)
        assert max(b - a for a, b in itertools.pairwise(xs)) < 0.1
        await pilot.press("r")  # the screen still answers keys at once
        assert "REPLACE" in screen_text(app).splitlines()[0]

    run_app(session, script)
