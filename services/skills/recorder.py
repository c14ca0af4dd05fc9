"""Rebuild a :class:`~services.skills.track.TrackSample` per tick from the robot's messages.

The same pairing (:class:`services.features.assembly.TickAssembler`) and the same
feature functions (:class:`services.features.registry.Registry`) as the feature service,
so a track's ``values`` equal the feature log's for the features both hold. Pure: no Zenoh.
"""

from __future__ import annotations

from collections import deque

from protocol.messages import Detections, FeatureSpec, RobotState, Scan, WorldMap
from services.features.assembly import Tick, TickAssembler
from services.features.registry import FrameInputs, Registry
from services.skills.track import TrackSample

#: Samples kept: an hour at 10 Hz (a demonstration is cut to its own stretch when it ends).
MAX_SAMPLES = 36_000


class ContextRecorder:
    """Turns state, scan and detections into one :class:`TrackSample` per tick."""

    def __init__(self, *, rate: float = 10.0, max_samples: int = MAX_SAMPLES) -> None:
        self.rate = rate
        self.registry: Registry | None = None
        self.world: WorldMap | None = None
        self._assembler = TickAssembler(rate=rate)
        self.samples: deque[TrackSample] = deque(maxlen=max_samples)
        self._last_t: float | None = None

    @property
    def specs(self) -> list[FeatureSpec]:
        """Every feature the track samples hold (empty until the map came)."""
        return self.registry.specs() if self.registry else []

    def set_map(self, world: WorldMap) -> None:
        """Build the registry of ``world`` (the first map only; the world is fixed per run)."""
        if self.registry is None:
            self.registry, self.world = Registry.for_map(world), world

    def on_state(self, state: RobotState, now: float) -> None:
        """Keep a state message; make the ticks it completes."""
        self._take(self._assembler.add_state(state, now))

    def on_detections(self, detections: Detections, now: float) -> None:
        """Keep a detections message; make the ticks it completes."""
        self._take(self._assembler.add_detections(detections, now))

    def on_scan(self, scan: Scan, now: float) -> None:
        """Keep a scan; a clock that went back (a restarted robot) forgets the old ticks."""
        if self._last_t is not None and scan.t < self._last_t - 1e-6:
            self._assembler.restart(scan.t)
            self.samples.clear()
            self._last_t = None
        self._take(self._assembler.add_scan(scan, now))

    def poll(self, now: float) -> None:
        """Make the ticks that waited long enough for a missing message."""
        self._take(self._assembler.poll(now))

    def between(self, t_start: float, t_end: float) -> list[TrackSample]:
        """The samples of ``[t_start, t_end]``, in time order."""
        return [s for s in self.samples if t_start - 1e-6 <= s.t <= t_end + 1e-6]

    @property
    def latest_t(self) -> float | None:
        """Sim time of the newest sample."""
        return self._last_t

    def _take(self, ticks: list[Tick]) -> None:
        if self.registry is None or self.world is None:
            return
        for tick in ticks:
            if tick.state is None:
                continue  # no pose for this tick: nothing to record
            snapshot = FrameInputs(tick.scan.t, tick.state, tick.scan, tick.detections, self.world)
            values = self.registry.evaluate(self.registry.names, snapshot, period=1.0 / self.rate)
            state = tick.state
            self.samples.append(
                TrackSample(
                    t=tick.scan.t,
                    x=state.pose.x,
                    y=state.pose.y,
                    theta=state.pose.theta,
                    v=state.v,
                    omega=state.omega,
                    holding=state.gripper.holding,
                    open=state.gripper.open,
                    raised=state.gripper.raised,
                    values=values,
                )
            )
            self._last_t = tick.scan.t
