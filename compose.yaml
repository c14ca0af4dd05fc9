# Apprentice on Docker Compose: one project image, built once, running the Zenoh router
# and each service as a Zenoh client of that router.
#
#   deploy/compose-up.sh                  # build, start, wait until every service is healthy
#   docker compose run --rm console       # the teaching console (Textual), in this terminal
#   open http://localhost:9090/?url=rerun%2Bhttp://localhost:9876/proxy   # Rerun web viewer
#
# Settings are environment variables with defaults (shell, or the .env file beside this
# file, which deploy/compose-up.sh writes so every later `docker compose` call uses the
# same files and settings): APPRENTICE_ROBOT, APPRENTICE_WORLD, APPRENTICE_SPEED ("max" for
# --max-speed), APPRENTICE_SEED, APPRENTICE_LOG_LEVEL, APPRENTICE_SEGMENTER_METHOD (robust,
# or paper ...: apprentice segmenter --help), APPRENTICE_SEGMENTER_ARGS (more segmentation
# flags), APPRENTICE_WEB_PORT, APPRENTICE_GRPC_PORT, APPRENTICE_ZENOH_PORT, APPRENTICE_BIND
# (the host address the bus port is published on: 127.0.0.1), APPRENTICE_IMAGE. Feature
# logs and Rerun recordings go to the named volume "recordings" (/data/logs,
# /data/recordings), the skills repertoire to the named volume "skills" (/data/skills).
#
# The bus is authenticated and access-controlled (protocol/security/): every container
# presents its own identity from a compose secret, made once with
#   python3 -m protocol.security credentials deploy/secrets
# (deploy/compose-up.sh does it). Secrets are mounted at run time, never built into the
# image. TLS: deploy/compose-up.sh -f deploy/tls.yaml (it stays on: see deploy/tls.yaml).
#
# Every container is hardened the same way (x-hardened): no capabilities, no privilege
# gain, a read-only root filesystem with a private /tmp; it writes only to its volume.
# Networks: "bus" (internal: no way out) joins every container; the router alone is also
# on "edge" (the published bus port), the mirror alone on "viewer" (the published viewer
# ports), and the viewer listens only there, so no other container can open it.
#
# A second robot is one more block per robot-bound service (deploy/second-robot.yaml).

name: apprentice

x-hardened: &hardened
  init: true # tini as PID 1: SIGTERM from `docker compose stop` reaches the service
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]
  read_only: true
  tmpfs: ["/tmp:size=64m,mode=1777"]
  restart: unless-stopped
  stop_grace_period: 10s

# What every Apprentice service shares: the image (built once, by the router below: never
# pulled, never built again per service), the volume, the bus settings. Each service adds
# its identity: APPRENTICE_ZENOH_USER and its password file (a secret).
x-apprentice: &apprentice
  <<: *hardened
  image: ${APPRENTICE_IMAGE:-apprentice:local}
  pull_policy: never
  depends_on:
    router:
      condition: service_healthy
  networks: [bus]
  volumes:
    - recordings:/data
  environment: &environment
    # The bus: a client of the router, never multicast (Docker networks have none).
    APPRENTICE_ZENOH_MODE: client
    APPRENTICE_ZENOH_CONNECT: tcp/router:7447
    APPRENTICE_ZENOH_NO_MULTICAST: "1"
    APPRENTICE_ZENOH_CONFIG: /app/deploy/zenoh-client.json5
    APPRENTICE_ZENOH_TLS_CA: ""
    # What to run.
    APPRENTICE_ROBOT: ${APPRENTICE_ROBOT:-r1}
    APPRENTICE_WORLD: ${APPRENTICE_WORLD:-single-room}
    APPRENTICE_SPEED: ${APPRENTICE_SPEED:-1}
    APPRENTICE_SEED: ${APPRENTICE_SEED:-0}
    APPRENTICE_LOG_LEVEL: ${APPRENTICE_LOG_LEVEL:-INFO}
    # Where recordings go (the volume).
    APPRENTICE_DATA: /data
    APPRENTICE_LOG_DIR: /data/logs

# Every service's healthcheck runs `apprentice health --service <name>` with the
# container's own environment, so it asks the same router about the same robot.
x-healthcheck: &healthcheck
  interval: 10s
  timeout: 10s
  retries: 3
  start_period: 90s
  # No start_interval: Docker Engine 20.10 refuses it (it needs Engine 25).

services:
  # The router: a Zenoh router session from the project image (deploy/router.py, the
  # zenoh of pyproject.toml) reading deploy/zenohd.json5. It owns the image's build.
  router:
    <<: *hardened
    image: ${APPRENTICE_IMAGE:-apprentice:local}
    build:
      context: .
      # The registry's python:3.11-slim, or a local base (deploy/compose-up.sh builds one
      # where no registry is reachable, and builds with the host's network for pip).
      args:
        BASE_IMAGE: ${APPRENTICE_BASE_IMAGE:-python:3.11-slim}
      network: ${APPRENTICE_BUILD_NETWORK:-default}
    entrypoint: ["python", "/app/deploy/router.py"]
    command: ["/etc/zenoh/zenohd.json5"]
    volumes:
      - ./deploy/zenohd.json5:/etc/zenoh/zenohd.json5:ro
    secrets: [zenoh-users] # the user:password dictionary every client is checked against
    environment:
      RUST_LOG: ${APPRENTICE_ROUTER_LOG:-info}
    networks: [bus, edge]
    ports:
      # Loopback by default; APPRENTICE_BIND=0.0.0.0 lets other machines join (README).
      - "${APPRENTICE_BIND:-127.0.0.1}:${APPRENTICE_ZENOH_PORT:-7447}:7447"
    healthcheck:
      <<: *healthcheck
      start_period: 30s
      # A client of itself: its listen endpoint, as the watcher of its own dictionary.
      test: ["CMD", "python", "/app/deploy/router.py", "--check", "/etc/zenoh/zenohd.json5"]

  robot:
    <<: *apprentice
    environment:
      <<: *environment
      APPRENTICE_ZENOH_USER: robot
      APPRENTICE_ZENOH_PASSWORD_FILE: /run/secrets/robot-password
    secrets: [robot-password]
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
    environment:
      <<: *environment
      APPRENTICE_ZENOH_USER: features
      APPRENTICE_ZENOH_PASSWORD_FILE: /run/secrets/features-password
    secrets: [features-password]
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
    secrets: [segmenter-password]
    # One segmenter for every robot on the bus; healthy once it serves one.
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        exec apprentice segmenter --robot '*' --log-level "$$APPRENTICE_LOG_LEVEL"
        --method "$$APPRENTICE_SEGMENTER_METHOD" $$APPRENTICE_SEGMENTER_ARGS
    healthcheck:
      <<: *healthcheck
      test: ["CMD", "apprentice", "health", "--service", "segmenter", "--robot", "*"]
    # The method (robust, the default; paper is the paper's Algorithm 1) and more flags.
    environment:
      <<: *environment
      APPRENTICE_ZENOH_USER: segmenter
      APPRENTICE_ZENOH_PASSWORD_FILE: /run/secrets/segmenter-password
      APPRENTICE_SEGMENTER_METHOD: ${APPRENTICE_SEGMENTER_METHOD:-robust}
      APPRENTICE_SEGMENTER_ARGS: ${APPRENTICE_SEGMENTER_ARGS:-}

  # Behavior labels after each boundary, and the repertoire (apprentice skills serve),
  # kept in its own named volume beside the recordings.
  skills:
    <<: *apprentice
    environment:
      <<: *environment
      APPRENTICE_ZENOH_USER: skills
      APPRENTICE_ZENOH_PASSWORD_FILE: /run/secrets/skills-password
      APPRENTICE_SKILLS_STORE: /data/skills
    secrets: [skills-password]
    volumes:
      - skills:/data/skills
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        exec apprentice skills --log-level "$$APPRENTICE_LOG_LEVEL" serve
        --robot "$$APPRENTICE_ROBOT" --store "$$APPRENTICE_SKILLS_STORE"
    healthcheck:
      <<: *healthcheck
      test: ["CMD", "apprentice", "health", "--service", "skills"]

  mirror:
    <<: *apprentice
    # One Rerun mirror for every robot; each start writes a new .rrd in the volume.
    environment:
      <<: *environment
      APPRENTICE_ZENOH_USER: mirror
      APPRENTICE_ZENOH_PASSWORD_FILE: /run/secrets/mirror-password
      APPRENTICE_WEB_PORT: ${APPRENTICE_WEB_PORT:-9090}
      APPRENTICE_GRPC_PORT: ${APPRENTICE_GRPC_PORT:-9876}
    networks: [bus, viewer]
    # The viewer binds the mirror's address on "viewer" alone: the network of its default
    # route ("bus" is internal and has none), where the published ports arrive.
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        mkdir -p "$$APPRENTICE_DATA/recordings" &&
        viewer=$$(python -c "import socket; s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.connect(('192.0.2.1', 9)); print(s.getsockname()[0])") &&
        exec apprentice mirror --robot '*'
        --save "$$APPRENTICE_DATA/recordings/mirror-$$(date +%Y%m%d-%H%M%S).rrd"
        --serve --bind "$$viewer" --web-port "$$APPRENTICE_WEB_PORT"
        --grpc-port "$$APPRENTICE_GRPC_PORT" --log-level "$$APPRENTICE_LOG_LEVEL"
    secrets: [mirror-password]
    ports:
      # Same port inside and out: the viewer page tells the browser the gRPC port. The
      # viewer has no authentication: loopback only (reach it through an SSH tunnel).
      - "127.0.0.1:${APPRENTICE_WEB_PORT:-9090}:${APPRENTICE_WEB_PORT:-9090}"
      - "127.0.0.1:${APPRENTICE_GRPC_PORT:-9876}:${APPRENTICE_GRPC_PORT:-9876}"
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
    environment:
      <<: *environment
      APPRENTICE_ZENOH_USER: console
      APPRENTICE_ZENOH_PASSWORD_FILE: /run/secrets/console-password
    secrets: [console-password]
    depends_on: &teaching
      robot:
        condition: service_healthy
      features:
        condition: service_healthy
      segmenter:
        condition: service_healthy

  teacher:
    <<: *apprentice
    profiles: ["teacher"] # a scripted demonstration: docker compose run --rm teacher
    restart: "no"
    entrypoint: ["python", "/app/deploy/teach.py"]
    command: ["--robot", "${APPRENTICE_ROBOT:-r1}"]
    environment:
      <<: *environment
      APPRENTICE_ZENOH_USER: teacher
      APPRENTICE_ZENOH_PASSWORD_FILE: /run/secrets/teacher-password
    secrets: [teacher-password]
    depends_on: *teaching

networks:
  bus:
    internal: true
  edge: {}
  viewer: {}

volumes:
  recordings:
  skills:

# Made by `python3 -m protocol.security credentials deploy/secrets` (APPRENTICE_SECRETS
# names another folder); bind-mounted at /run/secrets/<name>, one per container.
secrets:
  zenoh-users:
    file: ${APPRENTICE_SECRETS:-./deploy/secrets}/users.txt
  robot-password:
    file: ${APPRENTICE_SECRETS:-./deploy/secrets}/robot.password
  features-password:
    file: ${APPRENTICE_SECRETS:-./deploy/secrets}/features.password
  segmenter-password:
    file: ${APPRENTICE_SECRETS:-./deploy/secrets}/segmenter.password
  skills-password:
    file: ${APPRENTICE_SECRETS:-./deploy/secrets}/skills.password
  mirror-password:
    file: ${APPRENTICE_SECRETS:-./deploy/secrets}/mirror.password
  console-password:
    file: ${APPRENTICE_SECRETS:-./deploy/secrets}/console.password
  teacher-password:
    file: ${APPRENTICE_SECRETS:-./deploy/secrets}/teacher.password
  watcher-password:
    file: ${APPRENTICE_SECRETS:-./deploy/secrets}/watcher.password
