"""The two-paddle gripper with lift: servo targets, grasp detection, and the held box.

Grasping is physical contact first: the paddles close on the box through their force-
limited position servos and squeeze it (friction, contact forces). Once *both* paddles
touch the same box, a weld constraint between the lift and that box is engaged at their
current relative pose, and released the moment the paddles open. Why the weld: a pure
friction grasp at a 5 ms step slips and jitters when the base accelerates and turns
(the box creeps out between the paddles within a few metres), which breaks the
determinism the scripted demonstrations need; the weld only makes the grasp that the
contacts established rigid, so closing on air still holds nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sim.robot import LIFT_RAISED, PADDLE_CLOSED
from sim.types import GripperStatus

#: Motor speeds of the paddles and the lift, m/s.
PADDLE_SPEED = 0.3
LIFT_SPEED = 0.12
#: An action is done when its ramp has ended and the joints settled, or after this long, s.
ACTION_TIMEOUT = 3.0
ACTIONS = ("open", "close", "lift", "lower")


@dataclass
class _Servo:
    """One ramped position target for a joint pair."""

    target: float = 0.0
    command: float = 0.0
    speed: float = 0.1

    def update(self, dt: float) -> None:
        step = self.speed * dt
        self.command += max(-step, min(step, self.target - self.command))

    @property
    def ramped(self) -> bool:
        return abs(self.command - self.target) < 1e-9


class Gripper:
    """Drives the gripper actuators of one robot and tracks what it holds."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, boxes: list[str]) -> None:
        self.model, self.data = model, data
        self._act = {
            name: model.actuator(name).id for name in ("lift", "paddle_left", "paddle_right")
        }
        self._dof = {name: model.joint(name).dofadr[0] for name in self._act}
        self._lift_body = model.body("lift").id
        self._paddle_geoms = (model.geom("paddle_left").id, model.geom("paddle_right").id)
        self._boxes = {
            name: (model.body(name).id, model.geom(name).id, model.equality(f"grasp-{name}").id)
            for name in boxes
        }
        self.paddles = _Servo(speed=PADDLE_SPEED)
        self.lift = _Servo(speed=LIFT_SPEED)
        self.holding: str | None = None
        self._action: str | None = None
        self._elapsed = 0.0

    # --- commands --------------------------------------------------------------------

    def start(self, action: str) -> None:
        """Begin ``action`` (one of :data:`ACTIONS`); it replaces any action in progress."""
        if action not in ACTIONS:
            raise ValueError(f"unknown gripper action {action!r}: expected one of {ACTIONS}")
        if action == "open":
            self.release()
            self.paddles.target = 0.0
        elif action == "close":
            self.paddles.target = PADDLE_CLOSED
        elif action == "lift":
            self.lift.target = LIFT_RAISED
        else:
            self.lift.target = 0.0
        self._action, self._elapsed = action, 0.0

    @property
    def busy(self) -> bool:
        """True while an action is in progress."""
        return self._action is not None

    def status(self) -> GripperStatus:
        """What the robot reports: paddles open, lift raised, the box held."""
        return GripperStatus(
            open=self.paddles.target == 0.0,
            raised=self.lift.target > 0.0,
            holding=self.holding,
        )

    # --- physics ---------------------------------------------------------------------

    def update(self, dt: float) -> None:
        """Advance the ramps, set the actuator targets, engage a grasp, finish an action."""
        self.paddles.update(dt)
        self.lift.update(dt)
        ctrl = self.data.ctrl
        ctrl[self._act["lift"]] = self.lift.command
        ctrl[self._act["paddle_left"]] = self.paddles.command
        ctrl[self._act["paddle_right"]] = self.paddles.command
        if self.holding is None and self.paddles.target > 0.0:
            self._try_grasp()
        if self._action is not None:
            self._elapsed += dt
            qvel = self.data.qvel
            settled = all(abs(qvel[self._dof[n]]) < 0.01 for n in self._dof)
            ramped = self.paddles.ramped and self.lift.ramped
            if (ramped and settled) or self._elapsed > ACTION_TIMEOUT:
                self._action = None

    def _try_grasp(self) -> None:
        """Weld the box that both paddles touch, if any, at its current pose."""
        n = self.data.ncon
        if n == 0:
            return
        pairs = np.asarray(self.data.contact.geom[:n])
        left, right = self._paddle_geoms
        for name, (body, geom, eq) in self._boxes.items():
            with_box = pairs[(pairs == geom).any(axis=1)]
            if (with_box == left).any() and (with_box == right).any():
                self._weld(body, eq)
                self.holding = name
                return

    def _weld(self, body: int, eq: int) -> None:
        """Engage weld ``eq`` holding ``body`` where it is now, relative to the lift."""
        d = self.data
        lift_pos, lift_quat = d.xpos[self._lift_body], d.xquat[self._lift_body]
        # Weld data: anchor (3, on the box), relpose pos (3) and quat (4) of the box in the
        # lift frame, torque scale (1). Setting relpose to the current relative pose makes
        # the constraint satisfied at once, so engaging it does not jerk the box.
        inv = np.zeros(4)
        mujoco.mju_negQuat(inv, lift_quat)
        rel_pos = np.zeros(3)
        mujoco.mju_rotVecQuat(rel_pos, d.xpos[body] - lift_pos, inv)
        rel_quat = np.zeros(4)
        mujoco.mju_mulQuat(rel_quat, inv, d.xquat[body])
        self.model.eq_data[eq, 0:3] = 0.0
        self.model.eq_data[eq, 3:6] = rel_pos
        self.model.eq_data[eq, 6:10] = rel_quat
        self.model.eq_data[eq, 10] = 1.0
        d.eq_active[eq] = 1

    def release(self) -> None:
        """Let go of the held box (the weld switches off; the box falls or rests)."""
        if self.holding is not None:
            self.data.eq_active[self._boxes[self.holding][2]] = 0
            self.holding = None
