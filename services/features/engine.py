"""Everything the feature service decides, without Zenoh.

:class:`FeatureEngine` takes the robot's messages in the order they arrived and the
teacher's commands, and returns what to publish: feature frames, the feature-spec
announcement and the demonstration lifecycle. The service (:mod:`.service`) only moves
bytes between the bus and this object, so all of the behaviour is testable by hand.

Frames are paced in simulation time: one per tick of ``1/rate`` s, built when the scan
of that tick arrives (the robot publishes state, detections, then scan, with equal
``t``). A tick whose scan never came has no frame rather than a made-up one.

A demonstration is announced (``DemoStarted``) when it is accepted, stamped with the
tick its first frame is due at; only if the robot has not been heard from yet does the
announcement wait for that first frame.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from protocol.errors import ApprenticeError
from protocol.messages import (
    CommandReply,
    DemoCommand,
    DemoEnded,
    DemoStarted,
    Detections,
    FeatureFrame,
    FeaturesCommand,
    FeatureSpecs,
    RobotState,
    Scan,
    WorldMap,
)
from services.features.recording import DemoIds, Recording
from services.features.registry import Registry, Snapshot, UnknownFeatureError

log = logging.getLogger("apprentice.features")

Output = FeatureFrame | FeatureSpecs | DemoStarted | DemoEnded

# Slack when comparing a scan's time with a tick: times are sums of float steps.
_TICK_SLACK = 1e-6


@dataclass
class Outcome:
    """A command's reply and what to publish because of it."""

    reply: CommandReply
    outputs: list[Output] = field(default_factory=list)


class FeatureEngine:
    """Turns robot messages into feature frames and runs the demonstration lifecycle."""

    def __init__(
        self, *, robot: str, rate: float, log_dir: Path, select: Sequence[str] = ()
    ) -> None:
        if not 0.0 < rate <= 1000.0:
            raise ApprenticeError(f"feature rate must be in (0, 1000] Hz, got {rate}")
        self.robot = robot
        self.rate = rate
        self.log_dir = log_dir.resolve()
        self.registry: Registry | None = None
        self.selected: tuple[str, ...] = ()
        self._initial = tuple(select)
        self._world: WorldMap | None = None
        self._state: RobotState | None = None
        self._detections: Detections | None = None
        self._next_due: float | None = None
        self._last_frame_t: float | None = None
        self._seq = 0
        self._ids = DemoIds(self.log_dir, robot)
        self._recording: Recording | None = None
        self._early_scan: Scan | None = None

    @property
    def period(self) -> float:
        """Seconds of simulation time between frames."""
        return 1.0 / self.rate

    @property
    def demo(self) -> str | None:
        """The demonstration being recorded, if any."""
        return self._recording.demo if self._recording else None

    # --- inputs -----------------------------------------------------------------------------

    def set_map(self, world_map: WorldMap) -> list[Output]:
        """Build the registry for ``world_map`` and apply the start-up selection.

        Raises :class:`UnknownFeatureError` when the start-up selection names a feature
        this world does not have. A second map is ignored (the registry is fixed per run).
        """
        if self.registry is not None:
            return []
        registry = Registry.for_map(world_map)
        self.selected = registry.validate(self._initial) if self._initial else registry.names
        self.registry, self._world = registry, world_map
        log.info(
            "world %s: %d features available, recording %s",
            world_map.world,
            len(registry.names),
            ", ".join(self.selected),
        )
        outputs: list[Output] = [self.specs()]
        if self._early_scan is not None:
            # A --max-speed robot may be holding back for our first frame: make it from
            # the scan that came before the map rather than wait for one that won't come.
            outputs += self.on_scan(self._early_scan)
            self._early_scan = None
        return outputs

    def on_state(self, state: RobotState) -> None:
        """Keep the newest robot state."""
        self._state = state

    def on_detections(self, detections: Detections) -> None:
        """Keep the newest detections."""
        self._detections = detections

    def on_scan(self, scan: Scan) -> list[Output]:
        """A scan arrived: build this tick's frame if one is due."""
        if self.registry is None or self._world is None:
            self._early_scan = scan
            return []
        outputs: list[Output] = []
        t = scan.t
        if self._last_frame_t is not None and t <= self._last_frame_t:
            if t == self._last_frame_t:
                return []  # the same tick again: it already has its frame
            # Time went back: the robot restarted. Its clock starts over, so must ours;
            # a recording cannot continue across it (log times must increase).
            log.warning(
                "robot %s clock went back from %.3f s to %.3f s (robot restarted?)",
                self.robot,
                self._last_frame_t,
                t,
            )
            if self._recording is not None:
                log.warning("ending %s: its log cannot continue on a new clock", self.demo)
                outputs += self._end_recording()
                outputs.append(self.specs())
            self._next_due = None
        if self._next_due is None:
            self._next_due = math.ceil((t - _TICK_SLACK) * self.rate) / self.rate
        if t + _TICK_SLACK < self._next_due:
            return outputs
        self._next_due = (math.floor((t + _TICK_SLACK) * self.rate) + 1) / self.rate
        snapshot = Snapshot(
            t=t, state=self._state, scan=scan, detections=self._detections, world=self._world
        )
        values = self.registry.evaluate(self.selected, snapshot, period=self.period)
        frame = FeatureFrame(robot=self.robot, t=t, seq=self._seq, values=values, demo=self.demo)
        self._seq += 1
        self._last_frame_t = t
        if self._recording is not None:
            recording = self._recording
            if recording.started_t is None:
                recording.started_t = t
                outputs.append(self._started(recording))
            elif recording.frames == 0 and abs(recording.started_t - t) > _TICK_SLACK:
                log.warning(
                    "%s: announced to start at %.3f s, first frame at %.3f s (a scan was missed)",
                    recording.demo,
                    recording.started_t,
                    t,
                )
            recording.add(frame)
        outputs.append(frame)
        return outputs

    # --- commands ---------------------------------------------------------------------------

    def command_features(self, command: FeaturesCommand) -> Outcome:
        """Change the selection; refused mid-demonstration or for unknown names."""
        if self.registry is None:
            return self._refuse(self._waiting())
        if self._recording is not None:
            return self._refuse(
                f"demonstration {self.demo} is being recorded: the salient features can "
                "change only between demonstrations (stop it first)"
            )
        try:
            names = self.registry.validate(command.select)
        except UnknownFeatureError as exc:
            return self._refuse(str(exc))
        changed = names != self.selected
        self.selected = names
        log.info("selected features: %s", ", ".join(names))
        return Outcome(CommandReply(accepted=True), [self.specs()] if changed else [])

    def command_demo(self, command: DemoCommand) -> Outcome:
        """Start or stop a demonstration; start while recording or stop while idle is refused."""
        if command.action == "start":
            return self._start(command)
        if self._recording is None:
            return self._refuse("no demonstration is being recorded: start one first")
        demo = self.demo
        outputs = self._end_recording()
        outputs.append(self.specs())
        return Outcome(CommandReply(accepted=True, demo=demo), outputs)

    def close(self) -> list[Output]:
        """End the recording in progress, if any (the service is stopping)."""
        if self._recording is None:
            return []
        log.info("ending %s: the feature service is stopping", self.demo)
        return self._end_recording()

    def specs(self) -> FeatureSpecs:
        """The announcement of what is selected and what could be."""
        registry = self.registry
        return FeatureSpecs(
            robot=self.robot,
            rate=self.rate,
            selected=registry.specs(self.selected) if registry else [],
            available=registry.specs() if registry else [],
            demo=self.demo,
        )

    # --- internals --------------------------------------------------------------------------

    def _start(self, command: DemoCommand) -> Outcome:
        if self._recording is not None:
            return self._refuse(
                f"demonstration {self.demo} is already being recorded: stop it first",
                demo=self.demo,
            )
        if self.registry is None:
            return self._refuse(self._waiting())
        names = self.selected
        if command.features is not None:
            if not command.features:
                return self._refuse(
                    "name at least one feature to record, or leave 'features' out to record "
                    f"the current selection ({', '.join(self.selected)})"
                )
            try:
                names = self.registry.validate(command.features)
            except UnknownFeatureError as exc:
                return self._refuse(str(exc))
        demo = self._ids.peek()
        try:
            self._recording = Recording(
                log_dir=self.log_dir,
                robot=self.robot,
                demo=demo,
                rate=self.rate,
                features=self.registry.specs(names),
                name=command.name,
            )
        except ApprenticeError as exc:
            return self._refuse(str(exc))
        self._ids.take(demo)
        self.selected = names
        log.info("%s started (%s), recording %s", demo, command.name or "unnamed", ", ".join(names))
        outputs: list[Output] = [self.specs()]
        # Announce now, not at the first frame: a --max-speed robot with nothing queued
        # does not advance, and a teacher waits for DemoStarted before queueing its script.
        # Inputs are handled in arrival order, so the next tick due is exactly the time
        # of the demonstration's first frame.
        self._recording.started_t = self._first_tick()
        if self._recording.started_t is not None:
            outputs.append(self._started(self._recording))
        return Outcome(CommandReply(accepted=True, demo=demo), outputs)

    def _first_tick(self) -> float | None:
        """The time of the next frame, if the robot has been heard from."""
        if self._next_due is not None:
            return self._next_due
        heard = [m.t for m in (self._state, self._detections) if m is not None]
        if not heard:
            return None
        return math.ceil((max(heard) - _TICK_SLACK) * self.rate) / self.rate

    def _started(self, recording: Recording) -> DemoStarted:
        assert recording.started_t is not None
        return DemoStarted(
            robot=self.robot,
            demo=recording.demo,
            t=recording.started_t,
            rate=recording.rate,
            features=recording.features,
            name=recording.name,
        )

    def _end_recording(self) -> list[Output]:
        recording = self._recording
        assert recording is not None
        self._recording = None
        recording.close()
        outputs: list[Output] = []
        if recording.started_t is None:
            # Stopped before the robot was ever heard from: announce both ends so every
            # listener sees a started/ended pair.
            recording.started_t = self._last_frame_t or 0.0
            outputs.append(self._started(recording))
        t = recording.last_t if recording.last_t is not None else recording.started_t
        outputs.append(
            DemoEnded(
                robot=self.robot,
                demo=recording.demo,
                t=t,
                frames=recording.frames,
                log=str(recording.path),
            )
        )
        log.info("%s ended: %d frames in %s", recording.demo, recording.frames, recording.path)
        return outputs

    def _waiting(self) -> str:
        return (
            f"waiting for the robot's map (robot {self.robot}): is 'apprentice robot "
            f"--robot {self.robot}' running?"
        )

    @staticmethod
    def _refuse(reason: str, *, demo: str | None = None) -> Outcome:
        log.info("refused: %s", reason)
        return Outcome(CommandReply(accepted=False, reason=reason, demo=demo))
