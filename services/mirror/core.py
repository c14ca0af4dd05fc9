"""The mirror without the bus: routes decoded messages to one :class:`RobotScene` each.

:class:`Mirror` is what the service's worker thread calls; tests drive it directly too.
It checks that a payload names the robot its key names, creates a scene for each robot
it hears of, and re-sends the layout when a robot or a feature appears.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import rerun as rr

from protocol.bus import Throttle
from protocol.messages import (
    BehaviorRenamed,
    Boundary,
    Candidate,
    DemoEnded,
    DemoStarted,
    DemoSummary,
    Detections,
    FeatureFrame,
    FeatureSpecs,
    RobotState,
    Scan,
    SegmentLabel,
    WorldMap,
)
from services.mirror.blueprint import build_blueprint
from services.mirror.scene import RobotScene

log = logging.getLogger("apprentice.mirror")


#: The layout is sent at most once per this many seconds (a burst of new robots or
#: features becomes one layout; a layout of 64 features costs milliseconds to build).
LAYOUT_PERIOD = 1.0


class Mirror:
    """Draws every robot's messages into one recording, each under ``/<robot>``."""

    def __init__(self, recording: rr.RecordingStream, robots: tuple[str, ...] = ()) -> None:
        self.rec = recording
        self._warn = Throttle(log)  # per mirror: one mirror's warnings never mute another's
        self.scenes: dict[str, RobotScene] = {}
        self._layout_sent = -float("inf")
        self._layout_due = False
        for robot in robots:
            self.scene(robot)
        self._send_layout()

    def scene(self, robot: str) -> RobotScene:
        """The scene of ``robot``, created on first use."""
        scene = self.scenes.get(robot)
        if scene is None:
            scene = self.scenes[robot] = RobotScene(self.rec, robot)
            log.info("mirroring robot %s", robot)
        return scene

    def handle(self, robot: str, message: Any) -> bool:
        """Draw ``message`` that came on a key of ``robot``; False when it was dropped."""
        claimed = getattr(message, "robot", robot)
        if claimed != robot:
            self._warn.warn(
                f"robot/{robot}",
                f"dropped a {type(message).__name__} naming robot {claimed!r} that came on "
                f"a key of robot {robot!r}",
            )
            return False
        scene = self.scene(robot)
        match message:
            case RobotState():
                scene.on_state(message)
            case Scan():
                scene.on_scan(message)
            case Detections():
                scene.on_detections(message)
            case WorldMap():
                scene.on_map(message)
            case FeatureSpecs():
                scene.on_specs(message)
            case FeatureFrame():
                scene.on_frame(message)
            case Candidate():
                scene.on_candidate(message)
            case Boundary():
                scene.on_boundary(message)
            case DemoStarted():
                scene.on_demo_started(message)
            case DemoEnded():
                scene.on_demo_ended(message)
            case DemoSummary():
                scene.on_demo_summary(message)
            case SegmentLabel() | BehaviorRenamed():
                scene.on_label(message)
            case _:
                raise TypeError(f"the mirror cannot draw a {type(message).__name__}")
        if scene.layout_changed or self._layout_due:
            self._layout_due = True
            if time.monotonic() - self._layout_sent >= LAYOUT_PERIOD:
                self._send_layout()
        return True

    def _send_layout(self) -> None:
        self._layout_sent, self._layout_due = time.monotonic(), False
        for scene in self.scenes.values():
            scene.layout_changed = False
        self.rec.send_blueprint(
            build_blueprint(
                {r: s.features for r, s in self.scenes.items()},
                {r: s.path_from for r, s in self.scenes.items() if s.path_from is not None},
            ),
            make_active=True,
            make_default=True,
        )

    def restate(self) -> None:
        """A new recording file began: each robot's boxes, pose and plan drawn again."""
        for scene in self.scenes.values():
            scene.restate()

    def finish(self) -> None:
        """Place every boundary still waiting for a pose; call before closing the recording."""
        for scene in self.scenes.values():
            scene.finish()
        if self._layout_due:
            self._send_layout()
