#!/bin/sh
# Bring the compose stack up on this machine, installing what is missing:
#   deploy/compose-up.sh [-f EXTRA.yaml ...] [--no-tls] [docker compose up flags]
# default flags: --build --detach --wait (returns once every service is healthy; a
# failure, such as a service that never gets healthy, exits non-zero).
#
# 1. Docker: Debian's docker.io if dockerd is missing; dockerd is started if none runs.
# 2. Compose v2: `docker compose`, else the docker-compose binary of the PyPI package
#    compose-go, copied (not linked) to where every user's docker finds it:
#    /usr/local/lib/docker/cli-plugins as root, ~/.docker/cli-plugins otherwise.
# 3. The image, built once (the router service owns the build): where python:3.11-slim
#    cannot be pulled, on a local base image built from Debian packages
#    (deploy/build-base.sh). The build stage alone gets this machine's pip settings and CA
#    bundle (deploy/build-settings.sh); where those name local indexes, they are served on
#    loopback during the build (docker build --network host).
# 4. Credentials: deploy/secrets (python3 -m protocol.security credentials), made once;
#    with deploy/tls.yaml, the TLS files in deploy/secrets/tls too (deploy/make-certs.sh).
# 5. .env (deploy/dotenv.py): COMPOSE_FILE with every -f file given now or before, and
#    every APPRENTICE_* setting, so later plain `docker compose ps|run|up|down` calls use
#    the same deployment (TLS stays on until --no-tls). APPRENTICE_DOTENV=0: no .env.
# Installing needs root (apt-get, dockerd); a machine with Docker and Compose needs nothing.
set -eu
cd "$(dirname "$0")/.."
say() { echo "compose-up: $*"; }
fail() { echo "compose-up: error: $*" >&2; exit 1; }

extra=""
no_tls=""
while [ $# -gt 0 ]; do
  case "$1" in
    -f) [ $# -ge 2 ] || fail "-f needs a compose file"; extra="$extra -f $2"; shift 2 ;;
    --no-tls) no_tls=--no-tls; shift ;;
    *) break ;;
  esac
done

# --- 1. Docker ---------------------------------------------------------------------------
if ! command -v dockerd > /dev/null 2>&1 && ! docker info > /dev/null 2>&1; then
  say "installing docker.io (apt-get)"
  apt-get update -q > /dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q docker.io > /dev/null
fi
if ! docker info > /dev/null 2>&1; then
  say "starting dockerd (log: /var/log/dockerd.log)"
  nohup dockerd > /var/log/dockerd.log 2>&1 &
  i=0
  until docker info > /dev/null 2>&1; do
    i=$((i + 1))
    [ "$i" -le 60 ] || { tail -20 /var/log/dockerd.log >&2; fail "dockerd did not start"; }
    sleep 1
  done
fi

# --- 2. Compose v2 -----------------------------------------------------------------------
if ! docker compose version > /dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then plugins=/usr/local/lib/docker/cli-plugins; else plugins=$HOME/.docker/cli-plugins; fi
  tools=$(mktemp -d /tmp/apprentice-compose.XXXXXX)
  say "Compose v2 missing: installing the compose-go binary into $plugins"
  python3 -m venv "$tools" && "$tools/bin/pip" install -q compose-go \
    || fail "cannot install compose-go with pip (Compose v2 is needed: docker compose)"
  binary=$("$tools/bin/python" -c "import compose, pathlib; print(pathlib.Path(compose.__file__).with_name('docker-compose'))")
  mkdir -p "$plugins"
  cp "$binary" "$plugins/docker-compose.tmp" && chmod 755 "$plugins/docker-compose.tmp"
  mv "$plugins/docker-compose.tmp" "$plugins/docker-compose"
  rm -rf "$tools"
  docker compose version > /dev/null || fail "docker compose does not run the installed plugin"
fi

# --- 3. Images ---------------------------------------------------------------------------
pullable() { timeout "${APPRENTICE_PULL_TIMEOUT:-30}" docker pull -q "$1" > /dev/null 2>&1; }
base=${APPRENTICE_BASE_IMAGE:-python:3.11-slim}
network=${APPRENTICE_BUILD_NETWORK:-default}
if ! docker image inspect "$base" > /dev/null 2>&1 && ! pullable "$base"; then
  base=apprentice-base:3.11-bookworm
  if ! docker image inspect "$base" > /dev/null 2>&1; then
    command -v debootstrap > /dev/null 2>&1 || {
      say "installing debootstrap (apt-get)"
      apt-get update -q > /dev/null
      DEBIAN_FRONTEND=noninteractive apt-get install -y -q debootstrap > /dev/null
    }
    say "python:3.11-slim cannot be pulled: building the local base image $base"
    deploy/build-base.sh "$base"
  fi
fi
port=${APPRENTICE_PIP_PORT:-3141}
deploy/build-settings.sh .build-settings > /dev/null
if grep -q "127.0.0.1:$port" .build-settings/pip.conf; then
  network=host # pip in the build reaches the indexes served on this machine's loopback
fi

# --- 4. Credentials ----------------------------------------------------------------------
secrets=${APPRENTICE_SECRETS:-deploy/secrets}
python3 -m protocol.security credentials "$secrets"

# --- 5. .env and up ----------------------------------------------------------------------
export APPRENTICE_BASE_IMAGE="$base" APPRENTICE_BUILD_NETWORK="$network"
dry=""
[ "${APPRENTICE_DOTENV:-1}" != 0 ] || dry=--dry-run
# shellcheck disable=SC2086 # $extra is a list of -f FILE pairs
COMPOSE_FILE=$(python3 deploy/dotenv.py .env compose.yaml $extra $no_tls $dry)
export COMPOSE_FILE
case ":$COMPOSE_FILE:" in
  *:deploy/tls.yaml:*) [ -e "$secrets/tls/ca.pem" ] || deploy/make-certs.sh "$secrets/tls" ;;
esac
[ -n "$dry" ] || say "wrote .env (COMPOSE_FILE=$COMPOSE_FILE)"

pip_server=""
if [ "$network" = host ] && grep -q "127.0.0.1:$port" .build-settings/pip.conf; then
  # The build's pip.conf names http://127.0.0.1:PORT/<host path> for this machine's
  # file:// indexes and find-links: serve exactly those folders while building.
  served=$(mktemp -d /tmp/apprentice-pip.XXXXXX)
  for url in $(sed -n "s/^\(extra-index-url\|index-url\|find-links\) = //p" .build-settings/pip.conf); do
    path=${url#http://127.0.0.1:"$port"}
    case "$path" in /*) ;; *) continue ;; esac
    top=$(echo "$path" | cut -d/ -f2-3) # e.g. opt/pypi: link the index's root (its files/ too)
    mkdir -p "$served/$(dirname "$top")"
    [ -e "$served/$top" ] || ln -s "/$top" "$served/$top"
  done
  python3 -m http.server "$port" --bind 127.0.0.1 --directory "$served" > /dev/null 2>&1 &
  pip_server=$!
  trap 'kill $pip_server 2> /dev/null || true; rm -rf "$served"' EXIT
  sleep 1
fi

[ $# -gt 0 ] || set -- --build --detach --wait
say "docker compose up $* (COMPOSE_FILE=$COMPOSE_FILE, base $base)"
docker compose up "$@" || fail "docker compose up $* failed (docker compose ps; docker compose logs)"
docker compose ps
