"""The ``apprentice`` commands: each name, the module whose ``main(argv)`` runs it, its help.

A table only (no imports of the commands): :mod:`services.cli` dispatches on it, and the
launch room's in-process mode (:mod:`services.launch.inprocess`) finds a service's
parser, config and ``run`` through it.
"""

from __future__ import annotations

#: name -> (module with main(argv), one-line help). Order is the order ``--help`` shows.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("services.demo.cli", "run the paper's four demonstrations headless and score them"),
    "segment": ("services.segmenter.offline", "segment a recorded feature log offline"),
    "robot": ("services.robot.cli", "run the MuJoCo robot service (world, laser, camera, gripper)"),
    "features": ("services.features.cli", "run the feature service (the salient features)"),
    "segmenter": ("services.segmenter.cli", "run the online segmenter service"),
    "mirror": ("services.mirror.cli", "mirror a robot's run into the Rerun viewer"),
    "watch": ("services.watch", "print boundary and demonstration events from the bus"),
    "console": ("tui.cli", "open the Textual teaching console"),
    "up": ("services.launch.up", "start robot, features, segmenter and mirror on this machine"),
    "health": ("services.health", "exit 0 when a service's liveliness token is on the bus"),
    "skills": ("services.skills.cli", "behavior labels, the repertoire, task models, export"),
    "perform": ("services.skills.perform_cli", "perform a learned task model with the robot"),
    "security": (
        "protocol.security.cli",
        "make a secured bus's credentials, print its access list",
    ),
}
