"""The robot service loop: steps the simulation on its clock and publishes what it senses.

Every control period the loop answers waiting commands, steps the physics, and on the
sensor ticks publishes (same ``t``): at 20 Hz ``state``; at 10 Hz ``state``, then
``detections``, then ``scan`` (the feature service builds a frame when a tick's scan
arrives). Real time (scaled by ``speed``) always runs. ``max_speed`` steps only while
the robot has work, and holds back while the newest feature frame is ``lead`` sim
seconds behind, as long as a feature service for this robot is alive.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

import zenoh

from protocol.bus import WriterGuard
from protocol.errors import ApprenticeError
from protocol.messages import (
    MAX_POINTS,
    CommandReply,
    GripperCommand,
    StopCommand,
    VelocityCommand,
    WaitCommand,
    WaypointsCommand,
    encode,
)
from protocol.session import JSON
from services.robot import performance, tasks, translate, velocity
from services.robot.bus import Bus, Request, reply
from services.robot.config import RobotConfig
from services.robot.contact import pushes
from sim.simulation import CONTROL_PERIOD, Simulation

log = logging.getLogger("apprentice.robot")

#: Ticks (control periods) between state messages (20 Hz) and between scans (10 Hz).
STATE_EVERY = round(0.05 / CONTROL_PERIOD)
SCAN_EVERY = round(0.1 / CONTROL_PERIOD)
#: While idle in max-speed, the last state is repeated this often (wall s) for late joiners.
IDLE_STATE_PERIOD = 1.0
#: While held back for feature frames, the last tick is re-sent this often (wall s): a
#: feature service whose subscribers were not matched yet when it went out gets it again.
NUDGE_PERIOD = 0.5
CANCELLED = "cancelled: a stop arrived after this command"
#: Wall seconds of command handling between two simulation steps, at most.
ANSWER_BUDGET = 0.02
#: Queued waypoints at most (what a RobotState can carry); queued gripper tasks and waits.
MAX_QUEUED_WAYPOINTS = MAX_POINTS
MAX_QUEUED_GRIPPER = 64
#: In --max-speed, a burst of commands delays stepping by this many settle periods at most.
MAX_SETTLES = 10


def run(session: zenoh.Session, config: RobotConfig, stop: threading.Event) -> None:
    """Run the robot of ``config`` on ``session`` until ``stop`` is set."""
    world = config.build_world()
    sim = Simulation(
        world,
        seed=config.seed,
        cruise=config.cruise,
        laser_noise=config.laser_noise,
        camera_noise=config.camera_noise,
    )
    guard = WriterGuard(session, config.robot, "robot", log)
    try:
        guard.claim(config.robot)  # one robot service per id: refuse to be the second
    except ApprenticeError:
        guard.close()
        raise
    bus = Bus(session, config.robot, blocking=config.max_speed)
    truth = None
    mode = "max speed" if config.max_speed else f"{config.speed:g}x real time"
    log.info("robot %s in world %s, %s", config.robot, config.world, mode)
    try:
        truth = _performance(sim, bus, config)
        _publish_tick(sim, bus, config.robot)
        if config.max_speed:
            _run_max_speed(sim, bus, config, stop)
        else:
            _run_real_time(sim, bus, config, stop)
    finally:
        tasks.abandon(sim)
        if truth is not None:
            truth.write(sim)
        bus.close()
        guard.close()
        log.info("robot %s stopped at sim time %.2f s", config.robot, sim.t)


def _performance(sim: Simulation, bus: Bus, config: RobotConfig) -> performance.Truth | None:
    """A performance's taught map and ground-truth recorder (services/robot/performance.py)."""
    if config.taught_map is not None:
        bus.taught_map = performance.load_taught_map(Path(config.taught_map))
        performance.check_taught_map(bus.taught_map, sim)
    if config.truth_out is not None:
        bus.truth = performance.Truth(sim, Path(config.truth_out))
    return bus.truth


def _run_real_time(sim: Simulation, bus: Bus, config: RobotConfig, stop: threading.Event) -> None:
    wall0, sim0 = time.monotonic(), sim.t
    while not stop.is_set():
        _answer(sim, bus, config.robot)
        target = sim0 + (time.monotonic() - wall0) * config.speed
        steps = 0
        while sim.t + CONTROL_PERIOD <= target + 1e-9 and not stop.is_set():
            _step(sim, bus, config.robot)
            steps += 1
            if steps % SCAN_EVERY == 0:
                _answer(sim, bus, config.robot)  # stay responsive when catching up
        lag = sim0 + (time.monotonic() - wall0) * config.speed - sim.t
        if lag > 1.0:  # slower than real time: do not try to make up for the past
            log.warning("simulation %.1f s behind real time: dropping the backlog", lag)
            wall0, sim0 = time.monotonic(), sim.t
        bus.wake.wait(max(0.0, (CONTROL_PERIOD - lag) / config.speed))
        bus.wake.clear()


def _run_max_speed(sim: Simulation, bus: Bus, config: RobotConfig, stop: threading.Event) -> None:
    last_state = last_nudge = last_step = time.monotonic()
    while not stop.is_set():
        if _answer(sim, bus, config.robot):
            # A burst of commands (a scripted teacher) lands at one sim instant; a flood
            # that never pauses delays stepping by MAX_SETTLES settle periods at most.
            began = time.monotonic()
            deadline = began + config.settle
            latest = began + config.settle * MAX_SETTLES
            while time.monotonic() < deadline and not stop.is_set():
                bus.wake.wait(max(0.0, deadline - time.monotonic()))
                bus.wake.clear()
                if _answer(sim, bus, config.robot):
                    deadline = min(time.monotonic() + config.settle, latest)
        if bus.features_joined:
            # A feature service that just appeared has seen nothing yet: count from now.
            bus.features_joined = False
            bus.frame_t = max(bus.frame_t or 0.0, sim.t)
        held_back = bool(bus.features_alive) and sim.t >= (bus.frame_t or 0.0) + config.lead
        now = time.monotonic()
        if held_back and sim.busy and now - last_step > config.hold_timeout:
            log.warning(
                "no feature frame for %.0f s (newest at %.2f s, sim at %.2f s): stepping on",
                now - last_step,
                bus.frame_t or 0.0,
                sim.t,
            )
            _step(sim, bus, config.robot)
            while sim.ticks % SCAN_EVERY and sim.busy:  # on to the next scan: a fresh t
                _step(sim, bus, config.robot)
            last_step = time.monotonic()
            continue
        if sim.busy and not held_back:
            _step(sim, bus, config.robot)
            last_state = last_nudge = last_step = time.monotonic()
            continue
        if held_back and now - last_nudge > NUDGE_PERIOD and bus.last_tick:
            log.debug(
                "no feature frame after %.2f s: re-sending the tick at %.2f s", bus.frame_t, sim.t
            )
            for publisher, message in bus.last_tick:
                bus.publish(publisher, message)
            last_nudge = now
        if not sim.busy:
            last_step = now  # idle time is not time spent waiting for frames
        if not sim.busy and now - last_state > IDLE_STATE_PERIOD:
            bus.publish(bus.state, translate.state_message(sim, config.robot))
            last_state = now
        bus.wake.wait(0.1)
        bus.wake.clear()


def _step(sim: Simulation, bus: Bus, robot: str) -> None:
    sim.step()
    if sim.ticks % STATE_EVERY == 0:
        _publish_tick(sim, bus, robot)


def _publish_tick(sim: Simulation, bus: Bus, robot: str) -> None:
    """State at every 20 Hz tick; on 10 Hz ticks also detections, then scan (same t)."""
    state = translate.state_message(sim, robot)
    bus.publish(bus.state, state)
    if sim.ticks % SCAN_EVERY == 0:
        detections = translate.detections_message(sim, robot)
        scan = translate.scan_message(sim, robot)
        bus.publish(bus.detections, detections)
        bus.publish(bus.scan, scan)
        for moved in pushes(sim, bus.contacts, robot):  # boxes moved by contact, not held
            bus.publish(bus.box_moved, moved)
        bus.last_tick = [(bus.state, state), (bus.detections, detections), (bus.scan, scan)]
        if bus.truth is not None:
            bus.truth.tick(sim)


def _answer(sim: Simulation, bus: Bus, robot: str, budget: float = ANSWER_BUDGET) -> bool:
    """Carry out and answer waiting requests, urgent ones first; True if there was any.

    Stops after ``budget`` wall seconds (what is left waits for the next call, the loop
    is woken at once) so the simulation keeps stepping and publishing its state under a
    flood of commands; a stop or pause that comes in meanwhile is still handled next.
    """
    deadline = time.monotonic() + budget
    handled = False
    tasks.settle(sim)  # closes answered once their paddles stopped
    while (request := bus.next_request()) is not None:
        handled = True
        _handle(sim, bus, request, robot)
        if time.monotonic() >= deadline:
            if len(bus.requests) or len(bus.urgent):
                bus.wake.set()
            break
    return handled


def _handle(sim: Simulation, bus: Bus, request: Request, robot: str) -> None:
    if request.command is None:  # the map
        with request.query as query:
            world_map = translate.map_message(sim, robot, bus.taught_map)
            query.reply(request.key, encode(world_map), encoding=JSON)
        return
    command = request.command
    if not isinstance(command, StopCommand) and request.arrival < bus.stop_barrier:
        reply(request, CommandReply(accepted=False, reason=CANCELLED))
        return
    if isinstance(command, VelocityCommand):  # skills: services/robot/velocity.py
        reply(request, velocity.handle(sim, command))
        return
    if isinstance(command, GripperCommand | WaypointsCommand | WaitCommand):
        try:
            _check_caps(sim, command)
        except QueueFull as exc:
            reply(request, CommandReply(accepted=False, reason=str(exc), retryable=True))
            return
    if tasks.handle(sim, request):  # take, put, and a close answered when it has closed
        return
    try:
        if isinstance(command, StopCommand):
            bus.stop_barrier = max(bus.stop_barrier, request.arrival)
        translate.command(sim, command)
        answer = CommandReply(accepted=True)
        log.debug("accepted %s", _describe(command))
    except translate.REFUSALS as exc:
        answer = CommandReply(accepted=False, reason=str(exc))
        bus.throttle.warn(
            f"refused/{type(command).__name__}", f"refused {_describe(command)}: {exc}"
        )
    except Exception as exc:  # a bug: the query is still answered and the robot runs on
        log.exception("internal error on %s", _describe(command))
        answer = CommandReply(accepted=False, reason=f"internal error: {type(exc).__name__}")
    reply(request, answer)


class QueueFull(ApprenticeError):
    """A command that would take a task queue past its cap (retryable: it drains)."""


def _check_caps(sim: Simulation, command: object) -> None:
    """Refuse a command that would take the waypoint or gripper-task queue past its cap.

    Past :data:`~protocol.messages.MAX_POINTS` queued waypoints every ``RobotState``
    became undecodable (its ``waypoints`` list is capped there), and 10,000 queued
    gripper commands once left 2,040 tasks to run.
    """
    nav = sim.navigator
    if isinstance(command, WaypointsCommand) and command.action == "append":
        queued = nav.pending_waypoints
        if queued + len(command.points) > MAX_QUEUED_WAYPOINTS:
            raise QueueFull(
                f"waypoint queue full: {queued} queued, {len(command.points)} more would pass "
                f"the cap of {MAX_QUEUED_WAYPOINTS}; wait for some to be reached or replace"
            )
    elif (isinstance(command, GripperCommand) and command.queued) or isinstance(
        command, WaitCommand
    ):
        # Queued gripper actions and waits share one cap (3,754 waits were once queued).
        queued = len(nav.queue) - nav.pending_waypoints
        if queued >= MAX_QUEUED_GRIPPER:
            what = "wait" if isinstance(command, WaitCommand) else "gripper task"
            raise QueueFull(
                f"{what} queue full: {queued} gripper actions and waits queued, the cap is "
                f"{MAX_QUEUED_GRIPPER}; wait for some to be done"
            )


def _describe(command: object) -> str:
    name = type(command).__name__
    action = getattr(command, "action", "")
    points = getattr(command, "points", None)
    extra = f" {len(points)} point(s)" if points else ""
    queued = " (queued)" if getattr(command, "queued", False) else ""
    return f"{name} {action}{extra}{queued}".strip()
