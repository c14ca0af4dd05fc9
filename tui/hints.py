"""What to run to bring up a missing service, in the flags this console joined the bus with.

A console that connects to ``tcp/127.0.0.1:7447`` without multicast must not be told to
run ``apprentice robot --robot r1``: that robot would scout by multicast and never meet
it. The hint names ``apprentice up`` listening where the console connects, or the single
service with the same ``--connect``.
"""

from __future__ import annotations

from protocol.session import ZenohOptions

#: Where ``apprentice up`` listens unless told otherwise.
UP_DEFAULT = "tcp/127.0.0.1:7447"

#: Services whose command is not their name.
COMMANDS = {"skills": "skills serve"}


def bus_flags(options: ZenohOptions, *, connect_to: str | None = None) -> str:
    """The Zenoh flags another process needs to join the bus this console is on."""
    endpoint = connect_to or (options.connect[0] if options.connect else None)
    if endpoint is None and options.listen:
        endpoint = options.listen[0].replace("0.0.0.0", "127.0.0.1")
    parts = [f"--connect {endpoint}"] if endpoint else []
    if not options.multicast:
        parts.append("--no-multicast")
    return " ".join(parts)


def start_hint(robot: str, options: ZenohOptions, service: str | None = None) -> str:
    """How to start everything (``service=None``) or one ``service`` for ``robot``."""
    robot_flag = "" if robot == "r1" else f" --robot {robot}"
    if service is not None and (options.connect or options.listen):
        command = COMMANDS.get(service, service)
        return f"apprentice {command} --robot {robot} {bus_flags(options)}"
    if options.connect:
        return f"apprentice up{robot_flag} --listen {options.connect[0]}"
    if options.listen:
        return f"apprentice up{robot_flag} (then connect it: {bus_flags(options)})"
    # Scouting by multicast: up's router is found by connecting to it, not by scouting.
    return (
        f"apprentice up{robot_flag}, then start the console with "
        f"--connect {UP_DEFAULT} --no-multicast"
    )
