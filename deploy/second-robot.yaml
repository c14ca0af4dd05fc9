# A second robot, r2, on the same bus: one block per robot-bound service, nothing else.
#   deploy/compose-up.sh -f deploy/second-robot.yaml      (or docker compose -f compose.yaml
#   -f deploy/second-robot.yaml up); then APPRENTICE_ROBOT=r2 docker compose run --rm console
# (extends paths resolve from the project directory, where compose.yaml is.)
# The segmenter and the mirror of compose.yaml already serve every robot ('*').
services:
  robot-r2:
    extends: { file: compose.yaml, service: robot }
    environment:
      APPRENTICE_ROBOT: r2
      APPRENTICE_WORLD: ${APPRENTICE_WORLD_R2:-multi-room}
  features-r2:
    extends: { file: compose.yaml, service: features }
    environment:
      APPRENTICE_ROBOT: r2
  skills-r2:
    extends: { file: compose.yaml, service: skills }
    environment:
      APPRENTICE_ROBOT: r2
    volumes: !override
      - skills-r2:/data/skills

volumes:
  skills-r2:
