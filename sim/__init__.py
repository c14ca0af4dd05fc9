"""MuJoCo simulation of the robot and its worlds (no Zenoh here).

``Simulation(world, seed=0)`` owns the model and data; ``sim.worlds.load(name)`` builds a
world; ``sim.robot`` holds the robot's dimensions and its MJCF.
"""

from sim.errors import CommandRejected, SimError
from sim.simulation import CONTROL_PERIOD, Simulation
from sim.worlds import WORLDS, World, load

__all__ = ["CONTROL_PERIOD", "WORLDS", "CommandRejected", "SimError", "Simulation", "World", "load"]
