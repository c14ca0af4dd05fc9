"""Every key builder has a parser that inverts it and rejects keys of another form."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from protocol import keys
from protocol.errors import KeyFormatError

PAIRS: list[tuple[Callable[[str], str], Callable[[str], str], str]] = [
    (keys.state_key, keys.parse_state_key, "state"),
    (keys.scan_key, keys.parse_scan_key, "scan"),
    (keys.detections_key, keys.parse_detections_key, "detections"),
    (keys.map_key, keys.parse_map_key, "map"),
    (keys.features_key, keys.parse_features_key, "features"),
    (keys.feature_specs_key, keys.parse_feature_specs_key, "feature-specs"),
    (keys.candidates_key, keys.parse_candidates_key, "candidates"),
    (keys.boundaries_key, keys.parse_boundaries_key, "boundaries"),
    (keys.demo_key, keys.parse_demo_key, "demo"),
]


@pytest.mark.parametrize(
    ("build", "parse", "suffix"), PAIRS, ids=lambda p: getattr(p, "__name__", p)
)
def test_build_and_parse_are_inverse(
    build: Callable[[str], str], parse: Callable[[str], str], suffix: str
) -> None:
    key = build("r1")
    assert key == f"apprentice/@v2/r1/{suffix}"
    assert parse(key) == "r1"
    assert build("*") == f"apprentice/@v2/*/{suffix}"
    with pytest.raises(KeyFormatError, match="does not have the form"):
        parse(f"apprentice/@v2/r1/{suffix}/extra")
    with pytest.raises(KeyFormatError, match="does not have the form"):
        parse(f"apprentice/@v1/r1/{suffix}")  # another wire version
    with pytest.raises(KeyFormatError, match="invalid robot id"):
        parse(f"apprentice/@v2/R 1/{suffix}")


def test_commands_and_alive_keys() -> None:
    assert keys.cmd_key("r1", "gripper") == "apprentice/@v2/r1/cmd/gripper"
    assert keys.parse_cmd_key("apprentice/@v2/r2/cmd/waypoints") == ("r2", "waypoints")
    with pytest.raises(KeyFormatError, match="expected one of waypoints, stop"):
        keys.cmd_key("r1", "teleport")
    with pytest.raises(KeyFormatError):
        keys.parse_cmd_key("apprentice/@v2/r1/cmd/teleport")
    assert keys.alive_key("r1", "robot") == "apprentice/@v2/r1/alive/robot"
    assert keys.alive_key("*") == "apprentice/@v2/*/alive/*"
    assert keys.parse_alive_key("apprentice/@v2/r1/alive/segmenter") == ("r1", "segmenter")
    with pytest.raises(KeyFormatError, match="unknown service"):
        keys.alive_key("r1", "toaster")


@pytest.mark.parametrize("robot", ["", "R1", "r 1", "-r", "a" * 33, "r/1", "r*", "**"])
def test_bad_robot_ids_are_rejected_with_the_expected_form(robot: str) -> None:
    with pytest.raises(KeyFormatError, match="expected 1-32 characters"):
        keys.state_key(robot)


def test_robot_of_routes_wildcard_subscriptions() -> None:
    assert keys.robot_of("apprentice/@v2/r7/features") == "r7"
    with pytest.raises(KeyFormatError, match="does not start with"):
        keys.robot_of("other/@v2/r7/features")
