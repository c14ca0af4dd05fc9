#!/bin/sh
# The build machine's pip settings for the Dockerfile's build stage (never the image):
#   deploy/build-settings.sh [DIR]        # default .build-settings (the Dockerfile reads it)
# writes DIR/pip.conf (this machine's effective pip settings: file:// indexes and
# find-links rewritten to http://127.0.0.1:$APPRENTICE_PIP_PORT/<path>, which
# deploy/compose-up.sh serves during the build, docker build --network host) and
# DIR/ca-certificates.crt (this machine's CA bundle, so pip trusts what the host trusts).
# Only the build stage copies DIR; the final image holds neither file.
set -eu
dir=${1:-.build-settings}
port=${APPRENTICE_PIP_PORT:-3141}
mkdir -p "$dir"
bundle=/etc/ssl/certs/ca-certificates.crt
cert=""
if [ -r "$bundle" ]; then
  cp "$bundle" "$dir/ca-certificates.crt"
  cert=/tmp/build/ca-certificates.crt
fi
python3 - "$port" "$cert" > "$dir/pip.conf" <<'PY'
import subprocess, sys
port, cert = sys.argv[1], sys.argv[2]
out = subprocess.run([sys.executable, "-m", "pip", "config", "list"], capture_output=True, text=True).stdout
def local(value):
    parts = []
    for item in value.split():
        path = item[len("file://"):] if item.startswith("file://") else item
        if path.startswith("/"):
            item = f"http://127.0.0.1:{port}{path}"
        parts.append(item)
    return " ".join(parts)
settings = {}
for line in out.splitlines():
    key, _, value = line.partition("=")
    scope, _, name = key.partition(".")
    value = value.strip().strip("'\"")
    if name in {"cert", "constraint", "client-cert"} or not name:
        continue  # the cert is the copied bundle; host files do not exist in the build
    if name in {"index-url", "extra-index-url", "find-links"}:
        value = local(value)
    settings[name] = value
print("[global]")
if cert:
    print(f"cert = {cert}")
for name, value in settings.items():
    print(f"{name} = {value}")
PY
echo "build-settings: wrote $dir/pip.conf${cert:+ and $dir/ca-certificates.crt}"
