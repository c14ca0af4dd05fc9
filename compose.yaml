# Apprentice on Docker Compose: a pinned Zenoh router, and one project image running each
# service as a Zenoh client of that router.
#
#   docker compose up --build             # router, robot, features, segmenter, mirror
#   docker compose run --rm console       # the teaching console (Textual), in this terminal
#   open http://localhost:9090/?url=rerun%2Bhttp://localhost:9876/proxy   # Rerun web viewer
#
# Settings are environment variables with defaults (shell or an .env file beside this
# file): APPRENTICE_ROBOT, APPRENTICE_WORLD, APPRENTICE_SPEED ("max" for --max-speed),
# APPRENTICE_SEED, APPRENTICE_LOG_LEVEL, APPRENTICE_WEB_PORT, APPRENTICE_GRPC_PORT,
# APPRENTICE_ZENOH_PORT, APPRENTICE_IMAGE. Feature logs and Rerun recordings go to the
# named volume "recordings" (/data/logs, /data/recordings).
#
# A second robot is one more block per robot-bound service, no code change (the segmenter
# and the mirror serve every robot):
#
#   robot-r2:
#     extends: robot
#     environment: { APPRENTICE_ROBOT: r2, APPRENTICE_WORLD: multi-room }
#   features-r2:
#     extends: features
#     environment: { APPRENTICE_ROBOT: r2 }
#
# (deploy/second-robot.yaml holds exactly that: docker compose -f compose.yaml
# -f deploy/second-robot.yaml up.)

name: apprentice

# What every project container shares: the image, the volume, the bus settings.
x-apprentice: &apprentice
  image: ${APPRENTICE_IMAGE:-apprentice:local}
  build:
    context: .
  init: true # tini as PID 1: SIGTERM from `docker compose stop` reaches the service
  restart: unless-stopped
  stop_grace_period: 10s
  depends_on:
    router:
      condition: service_started
  volumes:
    - recordings:/data
  environment: &environment
    # The bus: a client of the router, never multicast (Docker networks have none).
    APPRENTICE_ZENOH_MODE: client
    APPRENTICE_ZENOH_CONNECT: tcp/router:7447
    APPRENTICE_ZENOH_NO_MULTICAST: "1"
    APPRENTICE_ZENOH_CONFIG: /app/deploy/zenoh-client.json5
    # What to run.
    APPRENTICE_ROBOT: ${APPRENTICE_ROBOT:-r1}
    APPRENTICE_WORLD: ${APPRENTICE_WORLD:-single-room}
    APPRENTICE_SPEED: ${APPRENTICE_SPEED:-1}
    APPRENTICE_SEED: ${APPRENTICE_SEED:-0}
    APPRENTICE_LOG_LEVEL: ${APPRENTICE_LOG_LEVEL:-INFO}
    # Where recordings go (the volume).
    APPRENTICE_DATA: /data
    APPRENTICE_LOG_DIR: /data/logs

# Every healthcheck runs `apprentice health --service <name>` with the container's own
# environment, so it asks the same router about the same robot as the service does.
x-healthcheck: &healthcheck
  interval: 15s
  timeout: 10s
  retries: 3
  start_period: 90s
  start_interval: 2s

services:
  router:
    image: eclipse/zenoh:1.10.2
    restart: unless-stopped
    command: ["-c", "/etc/zenoh/zenohd.json5"]
    volumes:
      - ./deploy/zenohd.json5:/etc/zenoh/zenohd.json5:ro
    environment:
      RUST_LOG: ${APPRENTICE_ROUTER_LOG:-info}
    ports:
      - "${APPRENTICE_ZENOH_PORT:-7447}:7447" # other machines join the bus here

  robot:
    <<: *apprentice
    # sh turns the container's environment into flags ($$ is a literal $ for compose),
    # so another robot only changes environment; exec keeps signals going to apprentice.
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        case "$$APPRENTICE_SPEED" in max) pace=--max-speed ;; *) pace="--speed $$APPRENTICE_SPEED" ;; esac;
        exec apprentice robot --robot "$$APPRENTICE_ROBOT" --world "$$APPRENTICE_WORLD"
        --seed "$$APPRENTICE_SEED" $$pace --log-level "$$APPRENTICE_LOG_LEVEL"
    healthcheck:
      <<: *healthcheck
      test: ["CMD", "apprentice", "health", "--service", "robot"]

  features:
    <<: *apprentice
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        exec apprentice features --robot "$$APPRENTICE_ROBOT" --log-dir "$$APPRENTICE_LOG_DIR"
        --log-level "$$APPRENTICE_LOG_LEVEL"
    healthcheck:
      <<: *healthcheck
      test: ["CMD", "apprentice", "health", "--service", "features"]

  segmenter:
    <<: *apprentice
    # One segmenter for every robot on the bus; healthy once it serves one.
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        exec apprentice segmenter --robot '*' --log-level "$$APPRENTICE_LOG_LEVEL"
    healthcheck:
      <<: *healthcheck
      test: ["CMD", "apprentice", "health", "--service", "segmenter", "--robot", "*"]

  mirror:
    <<: *apprentice
    # One Rerun mirror for every robot; each start writes a new .rrd in the volume.
    environment:
      <<: *environment
      APPRENTICE_WEB_PORT: ${APPRENTICE_WEB_PORT:-9090}
      APPRENTICE_GRPC_PORT: ${APPRENTICE_GRPC_PORT:-9876}
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        mkdir -p "$$APPRENTICE_DATA/recordings" &&
        exec apprentice mirror --robot '*'
        --save "$$APPRENTICE_DATA/recordings/mirror-$$(date +%Y%m%d-%H%M%S).rrd"
        --serve --bind 0.0.0.0 --web-port "$$APPRENTICE_WEB_PORT"
        --grpc-port "$$APPRENTICE_GRPC_PORT" --log-level "$$APPRENTICE_LOG_LEVEL"
    ports:
      # Same port inside and out: the viewer page tells the browser the gRPC port.
      - "${APPRENTICE_WEB_PORT:-9090}:${APPRENTICE_WEB_PORT:-9090}"
      - "${APPRENTICE_GRPC_PORT:-9876}:${APPRENTICE_GRPC_PORT:-9876}"
    healthcheck:
      <<: *healthcheck
      test: ["CMD", "apprentice", "health", "--service", "mirror", "--robot", "*"]

  console:
    <<: *apprentice
    profiles: ["console"] # not part of `up`: docker compose run --rm console
    restart: "no"
    stdin_open: true
    tty: true
    entrypoint: ["apprentice"]
    command: ["console", "--robot", "${APPRENTICE_ROBOT:-r1}", "--log-file", "/tmp/console.log"]
    depends_on:
      robot:
        condition: service_healthy
      features:
        condition: service_healthy
      segmenter:
        condition: service_healthy

volumes:
  recordings:
