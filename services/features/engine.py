"""Everything the feature service decides, without Zenoh.

:class:`FeatureEngine` takes the robot's messages in the order they arrived and the
teacher's commands, and returns what to publish: feature frames, the feature-spec
announcement and the demonstration lifecycle. The service (:mod:`.service`) only moves
bytes between the bus and this object, so all of the behaviour is testable by hand.

Frames are paced in simulation time: one per tick of ``1/rate`` s, built from the scan,
state and detections stamped with that tick's time (:mod:`.assembly` pairs them, as
they may arrive in any order across keys). A tick whose scan never came has no frame
rather than a made-up one.

A demonstration is announced (``DemoStarted``) when it is accepted, stamped with the
tick its first frame is due at; only if the robot has not been heard from yet does the
announcement wait for that first frame.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from protocol.bus import Throttle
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
from services.features.assembly import TICK_SLACK as _TICK_SLACK
from services.features.assembly import Tick, TickAssembler
from services.features.recording import DemoIds, Recording
from services.features.registry import FrameInputs, Registry, UnknownFeatureError

log = logging.getLogger("apprentice.features")

FeatureMessage = FeatureFrame | FeatureSpecs | DemoStarted | DemoEnded


@dataclass
class CommandResult:
    """A command's reply and what to publish because of it."""

    reply: CommandReply
    outputs: list[FeatureMessage] = field(default_factory=list)


class FeatureEngine:
    """Turns robot messages into feature frames and runs the demonstration lifecycle."""

    def __init__(
        self,
        *,
        robot: str,
        rate: float,
        log_dir: Path,
        select: Sequence[str] = (),
        max_wait: float = 0.25,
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
        self._assembler = TickAssembler(rate=rate, max_wait=max_wait)
        self._last_scan_t: float | None = None
        self._last_frame_t: float | None = None
        self._seq = 0
        self._ids = DemoIds(self.log_dir, robot)
        self._recording: Recording | None = None
        self._early_tick: Tick | None = None
        self._refusals = Throttle(log)

    @property
    def period(self) -> float:
        """Seconds of simulation time between frames."""
        return 1.0 / self.rate

    @property
    def demo(self) -> str | None:
        """The demonstration being recorded, if any."""
        return self._recording.demo if self._recording else None

    # --- inputs -----------------------------------------------------------------------------

    def set_map(self, world_map: WorldMap) -> list[FeatureMessage]:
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
        outputs: list[FeatureMessage] = [self.specs()]
        if self._early_tick is not None:
            # A --max-speed robot may be holding back for our first frame: make it from
            # the tick that came before the map rather than wait for one that won't come.
            outputs += self._frame(self._early_tick)
            self._early_tick = None
        return outputs

    def on_state(self, state: RobotState, now: float = 0.0) -> list[FeatureMessage]:
        """A robot state arrived (``now``: wall seconds, for the wait on late messages)."""
        return self._frames(self._assembler.add_state(state, now))

    def on_detections(self, detections: Detections, now: float = 0.0) -> list[FeatureMessage]:
        """Camera detections arrived."""
        return self._frames(self._assembler.add_detections(detections, now))

    def on_scan(self, scan: Scan, now: float = 0.0) -> list[FeatureMessage]:
        """A scan arrived: its tick's frame comes once that tick's state and detections are in."""
        outputs: list[FeatureMessage] = []
        t = scan.t
        if self._last_scan_t is not None and t <= self._last_scan_t + _TICK_SLACK:
            if t >= self._last_scan_t - _TICK_SLACK:
                return []  # the same tick again: it already has its frame
            # Time went back: the robot restarted. Its clock starts over, so must ours;
            # a recording cannot continue across it (log times must increase).
            log.warning(
                "robot %s clock went back from %.3f s to %.3f s (robot restarted?)",
                self.robot,
                self._last_scan_t,
                t,
            )
            if self._recording is not None:
                log.warning("ending %s: its log cannot continue on a new clock", self.demo)
                outputs += self._end_recording()
                outputs.append(self.specs())
            self._assembler.restart(t)
            self._last_frame_t = None
        self._last_scan_t = t
        return outputs + self._frames(self._assembler.add_scan(scan, now))

    def poll(self, now: float) -> list[FeatureMessage]:
        """Frames of ticks that waited ``max_wait`` wall seconds for a message, and frames a
        failed log took again (call often)."""
        written: list[FeatureMessage] = list(self._recording.retry()) if self._recording else []
        return written + self._frames(self._assembler.poll(now))

    def _frames(self, ticks: list[Tick]) -> list[FeatureMessage]:
        outputs: list[FeatureMessage] = []
        for tick in ticks:
            outputs += self._frame(tick)
        return outputs

    def _frame(self, tick: Tick) -> list[FeatureMessage]:
        if self.registry is None or self._world is None:
            self._early_tick = tick
            return []
        outputs: list[FeatureMessage] = []
        t = tick.scan.t
        snapshot = FrameInputs(
            t=t, state=tick.state, scan=tick.scan, detections=tick.detections, world=self._world
        )
        values = self.registry.evaluate(self.selected, snapshot, period=self.period)
        frame = FeatureFrame(robot=self.robot, t=t, seq=self._seq, values=values, demo=self.demo)
        self._seq += 1
        self._last_frame_t = t
        if self._recording is not None:
            recording = self._recording
            if recording.started_t is None:
                recording.started_t = t
                outputs.append(self._started(recording, seq=frame.seq))
            elif recording.frames == 0 and abs(recording.started_t - t) > _TICK_SLACK:
                log.warning(
                    "%s: announced to start at %.3f s, first frame at %.3f s (a scan was missed)",
                    recording.demo,
                    recording.started_t,
                    t,
                )
            # The log is the record: published only once it is in the log.
            outputs += recording.add(frame)
        else:
            outputs.append(frame)
        return outputs

    # --- commands ---------------------------------------------------------------------------

    def command_features(self, command: FeaturesCommand) -> CommandResult:
        """Change the selection; refused mid-demonstration or for unknown names."""
        if self.registry is None:
            return self._refuse(self._waiting(), retryable=True)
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
        return CommandResult(CommandReply(accepted=True), [self.specs()] if changed else [])

    def command_demo(self, command: DemoCommand) -> CommandResult:
        """Start or stop a demonstration; start while recording or stop while idle is refused."""
        if command.action == "start":
            return self._start(command)
        if self._recording is None:
            return self._refuse("no demonstration is being recorded: start one first")
        demo = self.demo
        outputs = self._end_recording()
        outputs.append(self.specs())
        return CommandResult(CommandReply(accepted=True, demo=demo), outputs)

    def close(self) -> list[FeatureMessage]:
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

    def _start(self, command: DemoCommand) -> CommandResult:
        if self._recording is not None:
            return self._refuse(
                f"demonstration {self.demo} is already being recorded: stop it first",
                demo=self.demo,
            )
        if self.registry is None:
            return self._refuse(self._waiting(), retryable=True)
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
        outputs: list[FeatureMessage] = [self.specs()]
        # Announce now, not at the first frame: a --max-speed robot with nothing queued
        # does not advance, and a teacher waits for DemoStarted before queueing its script.
        # Inputs are handled in arrival order, so the next tick due is exactly the time
        # of the demonstration's first frame.
        self._recording.started_t = self._first_tick()
        if self._recording.started_t is not None:
            outputs.append(self._started(self._recording))
        return CommandResult(CommandReply(accepted=True, demo=demo), outputs)

    def _first_tick(self) -> float | None:
        """The time of the next frame, if the robot has been heard from."""
        return self._assembler.next_tick

    def _started(self, recording: Recording, seq: int | None = None) -> DemoStarted:
        """The start event; ``seq`` is its first frame's (by default the next frame's)."""
        assert recording.started_t is not None
        return DemoStarted(
            robot=self.robot,
            demo=recording.demo,
            t=recording.started_t,
            rate=recording.rate,
            features=recording.features,
            name=recording.name,
            seq=self._seq if seq is None else seq,
        )

    def _end_recording(self) -> list[FeatureMessage]:
        recording = self._recording
        assert recording is not None
        self._recording = None
        outputs: list[FeatureMessage] = list(recording.retry())  # a last chance for waiting frames
        if recording.started_t is None:
            # Stopped before the robot was ever heard from: announce both ends so every
            # listener sees a started/ended pair.
            recording.started_t = self._last_frame_t or 0.0
            outputs.append(self._started(recording))
        recording.close()  # frames still waiting are given up: a gap at the end
        t = recording.last_t if recording.last_t is not None else recording.started_t
        outputs.append(
            DemoEnded(
                robot=self.robot,
                demo=recording.demo,
                t=t,
                frames=recording.frames,
                log=str(recording.path),
                seq=self._seq,
            )
        )
        log.info("%s ended: %d frames in %s", recording.demo, recording.frames, recording.path)
        return outputs

    def _waiting(self) -> str:
        return (
            f"waiting for the robot's map (robot {self.robot}): is 'apprentice robot "
            f"--robot {self.robot}' running?"
        )

    def _refuse(
        self, reason: str, *, demo: str | None = None, retryable: bool = False
    ) -> CommandResult:
        # A teacher polls until the map is in: that refusal only at DEBUG, the map
        # fetcher already says what the service is waiting for.
        # A flood of bad commands: one line, then at most one per 10 s with a count.
        level = logging.DEBUG if self.registry is None else logging.INFO
        self._refusals.warn("refused", f"refused: {reason}", level=level)
        return CommandResult(
            CommandReply(accepted=False, reason=reason, demo=demo, retryable=retryable)
        )
