#!/bin/sh
# A local base image for the Dockerfile where no image registry is reachable:
#   deploy/build-base.sh [NAME]          # default apprentice-base:3.11-bookworm
# Debian bookworm (debootstrap, minbase) with python3, venv and Debian's CA certificates,
# so it stands in for python:3.11-slim (docker build --build-arg BASE_IMAGE=NAME). It holds
# nothing of this machine: no CA bundle, no pip settings (the Dockerfile's build stage gets
# those from deploy/build-settings.sh, and the final image never sees them).
# Needs root, debootstrap and docker.
set -eu
name=${1:-apprentice-base:3.11-bookworm}
mirror=${APPRENTICE_DEBIAN_MIRROR:-http://deb.debian.org/debian}
work=$(mktemp -d /tmp/apprentice-base.XXXXXX)
trap 'rm -rf "$work"' EXIT
root="$work/rootfs"
echo "build-base: debootstrap bookworm from $mirror (about 2 minutes)"
debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates \
  bookworm "$root" "$mirror" > "$work/debootstrap.log" 2>&1 || {
  tail -20 "$work/debootstrap.log" >&2
  exit 1
}
# Nothing the image does not need: package lists and caches, logs.
rm -rf "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/*.bin "$root"/var/cache/apt/archives/*.deb \
  "$root"/var/log/*.log
tar -C "$root" -c . | docker import \
  --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
  --change 'ENV LANG=C.UTF-8' \
  --change 'CMD ["python3"]' \
  - "$name" > /dev/null
echo "build-base: imported $name"
