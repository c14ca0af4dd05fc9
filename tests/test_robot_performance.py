"""A robot in performance mode: its map carries the taught layout, never where the boxes
are now; when it stops it writes the ground truth (over real in-process Zenoh peers)."""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh

from protocol.bus import wait_for_map
from protocol.errors import ApprenticeError
from protocol.messages import MapObject
from services.robot.config import RobotConfig
from services.robot.performance import load_taught_map, save_taught_map
from services.robot.service import run
from services.robot.worlds import layout

Peers = Callable[[], zenoh.Session]


def test_a_performing_robot_serves_the_taught_map_not_the_moved_boxes(
    peers: Peers, tmp_path: Path
) -> None:
    taught = list(layout("pick-and-place").objects)
    red1 = next(o for o in taught if o.object_id == "red-1")
    save_taught_map(taught, tmp_path / "taught.json")
    moved = (red1.x + 1.0, red1.y + 0.5)  # where the box really stands: no map shows it
    config = RobotConfig(
        world="pick-and-place",
        max_speed=True,
        world_params={"red_1": moved},
        taught_map=str(tmp_path / "taught.json"),
        truth_out=str(tmp_path / "truth.json"),
    )
    server, client = peers(), peers()
    stop = threading.Event()
    thread = threading.Thread(target=run, args=(server, config, stop), daemon=True)
    thread.start()
    try:
        served = wait_for_map(client, "r1", timeout=20.0, retry=0.2)
        assert served is not None
        box = next(o for o in served.objects if o.object_id == "red-1")
        assert (box.x, box.y) == (red1.x, red1.y)  # the taught place, not the moved one
        assert not (tmp_path / "truth.json").exists()  # truth only after the fact
    finally:
        stop.set()
        thread.join(timeout=20.0)
    truth = json.loads((tmp_path / "truth.json").read_text())
    x, y, z = truth["boxes"]["red-1"]
    assert abs(x - moved[0]) < 0.02 and abs(y - moved[1]) < 0.02  # the world's truth
    assert abs(z - truth["rest_z"]["red-1"]) < 0.01 and truth["open"] and not truth["holding"]


def test_a_taught_map_must_be_well_formed_and_name_the_worlds_boxes(
    peers: Peers, tmp_path: Path
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"not": "a list"}')
    with pytest.raises(ApprenticeError, match="expected a JSON list of boxes"):
        load_taught_map(bad)
    with pytest.raises(ApprenticeError, match="cannot read taught map"):
        load_taught_map(tmp_path / "missing.json")
    save_taught_map([MapObject("green-9", "green", 1.0, 1.0, 0.2)], tmp_path / "alien.json")
    config = RobotConfig(world="pick-and-place", taught_map=str(tmp_path / "alien.json"))
    with pytest.raises(ApprenticeError, match="green-9"):
        run(peers(), config, threading.Event())
