"""``apprentice up`` runs the skills service (issue 19), its store beside the recordings."""

from __future__ import annotations

from pathlib import Path

from services.launch.up import banner, build_parser, config_from_args


def test_up_runs_the_skills_service_with_its_store_in_out_unless_told_not_to(
    tmp_path: Path,
) -> None:
    config = config_from_args(build_parser().parse_args(["--out", str(tmp_path), "--no-viewer"]))
    assert config.services == ("robot", "features", "segmenter", "mirror", "skills")
    argv = config.service_argv("skills", 0)
    assert argv[:2] == ["skills", "--log-level"] and argv[3:6] == ["serve", "--robot", "r1"]
    assert argv[argv.index("--store") + 1] == str(tmp_path / "skills")
    assert "--connect" in argv and "--no-multicast" in argv
    text = banner(config, None)
    assert "mirror, skills of robot r1 are alive" in text
    assert f"{tmp_path / 'skills'} (behaviors)" in text
    without = config_from_args(build_parser().parse_args(["--out", str(tmp_path), "--no-skills"]))
    assert "skills" not in without.services
    assert "(behaviors)" not in banner(without, None) and "mirror of robot" in banner(without, None)
