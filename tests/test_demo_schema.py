"""Scenario files: the schema's validation errors name the field; the built-ins are files."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from services.demo.scenario import builtin, schema, shipped
from services.demo.scenario.model import Done, Enters, Goto, Grip, Near, Sees, Toward, Wait
from services.demo.scenario.schema import ScenarioError

GOOD = """
description = "test"
features = ["wall.left", "wall.right"]
seeds = [4, 5]

[world]
name = "single-room"
params = { hallway_length = 5.0 }

[robot]
start = [1.0, 1.8, 90.0]
speed = 0.4

[sensors]
laser_noise = 0.02
camera_miss = 0.1

[places]
corner = [7.8, 0.75]

[[script]]
name = "hallway"
goto = [[3.8, 1.8]]

[[script]]
name = "out"
goto = ["corner", [11.95, 0.55]]

[[script]]
wait = 30

[[truth]]
label = "corridor-follow"

[[truth]]
label = "wall-follow-right"
when = { enters = { xmin = 5.0 } }

[[truth]]
label = "wall-follow-right"
when = { done = "out" }
"""


def _write(tmp_path: Path, text: str, name: str = "my.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_full_file_converts_to_a_scenario(tmp_path: Path) -> None:
    sc = schema.load(_write(tmp_path, GOOD))
    assert sc.name == "my" and sc.world == "single-room"
    assert sc.world_params == {"hallway_length": 5.0}
    assert sc.start == (1.0, 1.8, pytest.approx(math.pi / 2))
    assert sc.speed == 0.4 and sc.seeds == (4, 5)
    assert sc.sensors.laser_noise == 0.02 and sc.sensors.camera_miss == 0.1
    assert sc.script == (
        Goto(((3.8, 1.8),), "hallway"),
        Goto(((7.8, 0.75), (11.95, 0.55)), "out"),
        Wait(30.0),
    )
    assert [p.begins for p in sc.parts] == [None, Enters(xmin=5.0), Done("out")]
    assert [sc.dont_care(i) for i in range(3)] == [False, False, True]
    args = sc.robot_args()
    assert args[:2] == ("--world-param", "hallway_length=5.0")
    assert "--cruise" in args and args[args.index("--cruise") + 1] == "0.4"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            ('goto = ["corner", [11.95, 0.55]]', 'goto = ["corner", [11.95]]'),
            r"scenario my.toml: script\[1\].goto\[1\]: expected \[x, y\], a place name",
        ),
        (
            ('goto = ["corner", [11.95, 0.55]]', 'goto = ["kitchen"]'),
            r"script\[1\].goto\[0\]: unknown place 'kitchen', expected one of",
        ),
        (("speed = 0.4", 'speed = "fast"'), r"robot.speed: expected float, got str"),
        (("speed = 0.4", "speed = 3.0"), r"robot.speed: expected float <= 1.2"),
        (("laser_noise = 0.02", "laser_nois = 0.02"), r"sensors: object contains unknown field"),
        (('name = "single-room"', 'name = "moon"'), r"world.name: unknown world 'moon'"),
        (("hallway_length = 5.0", "hallway = 5.0"), r"world.params: .*unexpected keyword"),
        (('"wall.right"]', '"wall.rihgt"]'), r"features\[1\]: unknown feature 'wall.rihgt'"),
        (("wait = 30", 'wait = 30\ngrip = "open"'), r"script\[2\]: expected exactly one of"),
        (('when = { done = "out" }', 'when = { done = "nope" }'), r"truth\[2\].when.done: no"),
        (
            ('when = { done = "out" }', 'when = { enters = { xmin = 1 }, done = "out" }'),
            r"truth\[2\].when: expected exactly one of enters, done, near, sees",
        ),
        (('when = { done = "out" }', ""), r"truth\[2\].when: expected a trigger"),
        (("seeds = [4, 5]", "seeds = []"), r"seeds: expected array of length >= 1"),
    ],
)
def test_errors_name_the_field(tmp_path: Path, change: tuple[str, str], message: str) -> None:
    old, new = change
    assert old in GOOD
    with pytest.raises(ScenarioError, match=message):
        schema.load(_write(tmp_path, GOOD.replace(old, new, 1)))


def test_not_toml_and_missing_file_are_clear(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"my\.toml: not valid TOML"):
        schema.load(_write(tmp_path, "features = [\n"))
    with pytest.raises(ScenarioError, match="does not exist"):
        schema.load(tmp_path / "nope.toml")
    with pytest.raises(ScenarioError, match="script: expected array of length >= 1"):
        schema.load(_write(tmp_path, "script = []\n" + GOOD.split("[[script]]")[0]))


def test_base_overrides_a_builtin_and_keeps_its_route(tmp_path: Path) -> None:
    path = _write(tmp_path, 'base = "zigzag"\n[robot]\nspeed = 0.8\n', "fast.toml")
    fast = schema.load(path)
    paper = builtin.get("zigzag")
    assert fast.name == "fast" and fast.speed == 0.8 and paper.speed == 0.5
    assert fast.script == paper.script and fast.parts == paper.parts
    with pytest.raises(ScenarioError, match="base: 'nowhere' is neither a built-in"):
        schema.load(_write(tmp_path, 'base = "nowhere"\n', "bad.toml"))
    with pytest.raises(ScenarioError, match="includes itself"):
        schema.load(_write(tmp_path, 'base = "loop.toml"\n', "loop.toml"))


def test_the_builtins_are_files_with_every_kind_of_step_and_trigger() -> None:
    assert list(builtin.SCENARIOS) == ["clockwise", "zigzag", "multi-room", "pick-and-place"]
    for name in builtin.PAPER:
        assert shipped.builtin_path(name).is_file()
        assert builtin.get(name).source.endswith(f"paper/{name}.toml")
    pnp = builtin.get("pick-and-place")
    assert isinstance(pnp.script[0], Goto) and isinstance(pnp.script[0].points[0], Toward)
    assert isinstance(pnp.script[1], Grip)
    assert any(isinstance(p.begins, Near) for p in pnp.parts)
    # The clockwise corners keep the label: don't-cares, not boundaries.
    cw = builtin.get("clockwise")
    assert [cw.dont_care(i) for i in range(len(cw.parts))] == [False, False, True, True, True]


def test_sees_trigger_needs_a_known_box(tmp_path: Path) -> None:
    text = GOOD.replace('when = { done = "out" }', 'when = { sees = "red-1" }')
    with pytest.raises(ScenarioError, match=r"truth\[2\].when.sees: unknown place 'red-1'"):
        schema.load(_write(tmp_path, text))
    text = text.replace('"red-1"', '"corner", after = "out", range = 3.0')
    sc = schema.load(_write(tmp_path, text))
    assert sc.parts[2].begins == Sees("corner", after="out", range=3.0)


def test_every_shipped_suite_file_loads_and_has_unique_names() -> None:
    paths = shipped.suite_paths()
    loaded = [schema.load(p) for p in paths]
    names = [s.name for s in loaded]
    assert len(set(names)) == len(names) >= 15
    assert {s.world for s in loaded} == {"single-room", "multi-room", "pick-and-place"}
    assert all(len(s.seeds) >= 3 for s in loaded)
