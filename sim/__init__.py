"""MuJoCo simulation of the robot and its worlds (no Zenoh, no wire types here).

``Simulation(world, seed=0)`` owns the model and data; ``sim.worlds.load(name)`` builds a
world; ``sim.robot`` holds the robot's dimensions and its MJCF; ``sim.types`` the plain
types the simulation takes and returns (``services/robot/translate.py`` turns them into
messages); ``sim.errors`` its own errors, under ``SimulationError``.
"""

from sim.errors import CommandRejected, SimError, SimulationError
from sim.simulation import CONTROL_PERIOD, Simulation
from sim.worlds import WORLDS, World, load

__all__ = [
    "CONTROL_PERIOD",
    "WORLDS",
    "CommandRejected",
    "SimError",
    "Simulation",
    "SimulationError",
    "World",
    "load",
]
