"""The feature service's publishers, and which message goes where."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import zenoh
from zenoh.ext import CacheConfig, MissDetectionConfig, declare_advanced_publisher

from protocol import keys
from protocol.messages import DemoEnded, DemoStarted, FeatureFrame, FeatureSpecs, encode
from protocol.session import JSON
from services.features.engine import FeatureMessage
from services.features.recording import write_ended

#: Frames kept for late joiners: an hour of demonstration at 10 Hz.
FRAME_HISTORY = 36_000
#: Lifecycle events kept for late joiners.
DEMO_HISTORY = 64


class Publishers:
    """The service's three advanced publishers, and which message goes where."""

    def __init__(self, session: zenoh.Session, robot: str) -> None:
        def declare(key: str, history: int) -> Any:
            # Reliable and blocking: a frame or lifecycle event is never dropped for
            # speed; the cache lets a restarted segmenter recover a whole demonstration.
            return declare_advanced_publisher(
                session,
                key,
                encoding=JSON,
                congestion_control=zenoh.CongestionControl.BLOCK,
                reliability=zenoh.Reliability.RELIABLE,
                cache=CacheConfig(max_samples=history),
                sample_miss_detection=MissDetectionConfig(heartbeat=None, sporadic_heartbeat=1.0),
                publisher_detection=True,
            )

        self._session = session
        self._unmarked: list[DemoEnded] = []  # ends not yet marked beside their logs
        self.frames = declare(keys.features_key(robot), FRAME_HISTORY)
        self.specs = declare(keys.feature_specs_key(robot), 1)
        self.demo = declare(keys.demo_key(robot), DEMO_HISTORY)
        self.all = (self.frames, self.specs, self.demo)

    def publish(self, outputs: Sequence[FeatureMessage], *, mark: bool = True) -> None:
        """Put each output on its key, in order.

        A demonstration's start and end go in band on the frames key (its first and last
        message there), and on the demo key for observers that do not read frames.
        ``mark``: ends are marked beside their logs (see :meth:`_mark_ended`); not on the
        way out, when the bus may already be gone (a killed ``apprentice up`` takes its
        router along): the next service closes those again, which changes nothing.
        """
        for output in outputs:
            if isinstance(output, FeatureFrame):
                self.frames.put(encode(output), encoding=JSON)
            elif isinstance(output, FeatureSpecs):
                self.specs.put(encode(output), encoding=JSON)
            elif isinstance(output, DemoStarted | DemoEnded):
                payload = encode(output)
                self.frames.put(payload, encoding=JSON)
                self.demo.put(payload, encoding=JSON)
                if mark and isinstance(output, DemoEnded) and output.log is not None:
                    self._unmarked.append(output)
        if self._unmarked:
            self._mark_ended()

    def _mark_ended(self) -> None:
        """Mark published ends beside their logs, once someone was there to hear them.

        An end published with no router or peer connected (``apprentice up`` killed with
        its router) reached nobody: its log stays open, and the next feature service
        closes it again (:mod:`.recovery`).
        """
        info = self._session.info
        if not (info.routers_zid() or info.peers_zid()):
            return
        for ended in self._unmarked:
            assert ended.log is not None
            write_ended(Path(ended.log), ended)
        self._unmarked.clear()
