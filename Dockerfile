# One image for every Apprentice process: `apprentice <command>` is the entrypoint.
#   docker build -t apprentice:local .
#   docker run --rm apprentice:local --help
# compose.yaml runs the Zenoh router and every service from it, in client mode.
# The base: the official image; deploy/compose-up.sh passes a locally built one where no
# registry is reachable (deploy/build-base.sh).
ARG BASE_IMAGE=python:3.11-slim

# --- build stage: dependencies and the project's wheel --------------------------------------
# Only this stage sees the build machine's pip settings and CA bundle (.build-settings/,
# written by deploy/build-settings.sh; optional): the final image copies the result alone.
FROM ${BASE_IMAGE} AS build
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_CONFIG_FILE=/tmp/build/pip.conf
WORKDIR /src
# Dependencies first, read from pyproject.toml alone, so editing the code does not
# reinstall MuJoCo, Rerun and Zenoh (cached until pyproject.toml or the settings change).
# The [s] makes the settings folder optional (a glob matching nothing copies nothing).
COPY pyproject.toml .build-setting[s] /tmp/build/
RUN python3 -c "import tomllib; p = tomllib.load(open('/tmp/build/pyproject.toml', 'rb')); print('\n'.join(p['project']['dependencies'])); open('/tmp/build/backend.txt', 'w').write('\n'.join(p['build-system']['requires']))" > /tmp/build/requirements.txt \
    && python3 -m venv /opt/apprentice \
    && /opt/apprentice/bin/pip install -r /tmp/build/requirements.txt \
    && python3 -m venv /opt/tools \
    && /opt/tools/bin/pip install -r /tmp/build/backend.txt
# The project as a wheel, built without any index (so a code change builds offline).
COPY pyproject.toml README.md ./
COPY protocol ./protocol
COPY services ./services
COPY sim ./sim
COPY tui ./tui
RUN /opt/tools/bin/pip wheel --no-deps --no-build-isolation --no-index --wheel-dir /wheels .

# --- the image ------------------------------------------------------------------------------
FROM ${BASE_IMAGE}
ENV PATH=/opt/apprentice/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_INDEX=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MUJOCO_GL=disable \
    APPRENTICE_LOG_DIR=/data/logs
# The dependencies (the same layer until pyproject.toml changes), then the project's wheel,
# installed without an index: no source tree, no build/ copy of it.
COPY --from=build /opt/apprentice /opt/apprentice
COPY --from=build /wheels /tmp/wheels
RUN pip install --no-deps /tmp/wheels/*.whl && rm -rf /tmp/wheels && apprentice --help > /dev/null

WORKDIR /app
# The router's and the clients' Zenoh settings, deploy/teach.py, deploy/router.py.
COPY deploy ./deploy

# Non-root. /data and /data/skills belong to it, so the named volumes mounted there (the
# recordings, the skills store) take that ownership. No VOLUME: a volume the image
# declares becomes an anonymous volume wherever compose mounts none.
RUN useradd --create-home --uid 10001 --user-group apprentice \
    && mkdir -p /data/logs /data/recordings /data/skills \
    && chown -R apprentice:apprentice /data
USER apprentice

# 9090: the Rerun web viewer, 9876: its gRPC data server (apprentice mirror --serve).
EXPOSE 9090 9876

ENTRYPOINT ["apprentice"]
CMD ["--help"]
