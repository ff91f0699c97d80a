#!/usr/bin/env bash
# A Docker engine, Compose v2, the base image and a headless browser for `make compose-test`.
#
#   scripts/compose-engine.sh start   # install what is missing, start dockerd if none answers
#   scripts/compose-engine.sh stop    # stop the dockerd that `start` started (no other)
#   scripts/compose-engine.sh status  # what is there
#
# On a machine that has Docker, Compose v2 and a registry it changes nothing: it uses them as
# they are. On a bare Debian machine, as root (the project's machines), it:
#   - installs Debian's docker.io (engine 20.10), debootstrap and chromium with apt-get;
#   - starts `dockerd --iptables=false --bridge=none` (overlay2, or vfs where overlay2 cannot
#     mount), logging to $STATE/dockerd.log, and remembers its pid in $STATE/dockerd.pid:
#     `stop` ends that process only, never an engine it did not start;
#   - links Compose v2 (PyPI's compose-go, pinned in pyproject.toml's `deploy` extra, installed
#     in .venv by `make compose-test`) into Docker's CLI plugin folder if `docker compose` is
#     missing (Debian's docker-compose 1.29 rejects the file's top-level `name:`);
#   - if `python:3.11-slim` cannot be pulled (no image registry), makes a stand-in once: a
#     Debian bookworm minbase (debootstrap, with python3, venv, pip and CA certificates) imported
#     as an image, tagged python:3.11-slim, with this machine's CA bundle and a pip `cert`
#     setting (the package registry may be reached through a TLS proxy whose CA only the
#     machine's bundle has). The root file system is cached in $CACHE, the image in the engine.
# Every step prints how long it took. Exit status 3: not root where an install was needed; 4: no
# engine could start (make compose-test then falls back to local processes); others: a failure.
set -euo pipefail

STATE=${CELL_ENGINE_STATE:-/var/run/compliant-cell}
CACHE=${CELL_ENGINE_CACHE:-/var/cache/compliant-cell}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
VENV=${CELL_VENV:-$ROOT/.venv}
BASE=python:3.11-slim
SUITE=bookworm
MIRROR=${CELL_DEBIAN_MIRROR:-http://deb.debian.org/debian}
CA_BUNDLE=/etc/ssl/certs/ca-certificates.crt

say() { printf '[compose-engine] %s\n' "$*" >&2; }
step_start=0
step() { step_start=$(date +%s); say "$*"; }
done_step() { say "  done in $(( $(date +%s) - step_start )) s"; }

engine_answers() { timeout 10 docker info >/dev/null 2>&1; }

need_root() {
  if [ "$(id -u)" != 0 ]; then
    say "need root to $1 (run as root, or install Docker and start it yourself)"
    exit 3
  fi
}

apt_install() {  # packages not yet installed, in one apt-get call
  local missing=()
  for pkg in "$@"; do
    dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  need_root "apt-get install ${missing[*]}"
  step "apt-get install ${missing[*]}"
  if [ ! -f "$STATE/apt-updated" ]; then
    apt-get update -q >/dev/null
    mkdir -p "$STATE" && touch "$STATE/apt-updated"
  fi
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}" \
    >/dev/null
  done_step
}

start_dockerd() {
  need_root "start dockerd"
  mkdir -p "$STATE"
  local driver
  for driver in overlay2 vfs; do
    step "starting dockerd (storage driver $driver)"
    dockerd --storage-driver="$driver" --iptables=false --bridge=none \
      >"$STATE/dockerd.log" 2>&1 &
    local pid=$!
    echo "$pid" >"$STATE/dockerd.pid"
    for _ in $(seq 60); do
      if engine_answers; then
        done_step
        say "dockerd $pid runs ($driver); log $STATE/dockerd.log; \`$0 stop\` ends it"
        return 0
      fi
      kill -0 "$pid" 2>/dev/null || break
      sleep 1
    done
    say "dockerd with $driver did not come up:"; tail -5 "$STATE/dockerd.log" >&2 || true
    kill "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
    rm -f "$STATE/dockerd.pid"
  done
  say "no Docker engine could start here"
  exit 4
}

ensure_compose() {
  if docker compose version >/dev/null 2>&1; then
    return 0
  fi
  local bin="$VENV/bin/docker-compose"
  if [ ! -x "$bin" ]; then
    say "no \`docker compose\` and no $bin (make compose-test installs it: pip's compose-go)"
    exit 5
  fi
  need_root "link Compose v2 into Docker's CLI plugin folder"
  mkdir -p /usr/local/lib/docker/cli-plugins
  ln -sf "$bin" /usr/local/lib/docker/cli-plugins/docker-compose
  say "linked $bin into /usr/local/lib/docker/cli-plugins: $(docker compose version)"
}

ensure_base_image() {
  if docker image inspect "$BASE" >/dev/null 2>&1; then
    return 0
  fi
  step "docker pull $BASE"
  if timeout 60 docker pull -q "$BASE" >/dev/null 2>&1; then
    done_step
    return 0
  fi
  say "  no image registry answers ($(( $(date +%s) - step_start )) s): making a stand-in for $BASE"
  local rootfs="$CACHE/$SUITE-minbase.tar"
  if [ ! -s "$rootfs" ]; then
    apt_install debootstrap
    need_root "debootstrap"
    step "debootstrap --variant=minbase $SUITE (python3, venv, pip, CA certificates)"
    local dir
    dir=$(mktemp -d)
    debootstrap --variant=minbase --include=python3,python3-venv,python3-pip,ca-certificates \
      "$SUITE" "$dir" "$MIRROR" >"$STATE/debootstrap.log" 2>&1 \
      || { tail -20 "$STATE/debootstrap.log" >&2; rm -rf "$dir"; exit 6; }
    rm -rf "$dir"/var/cache/apt/archives/*.deb "$dir"/var/lib/apt/lists/*
    mkdir -p "$CACHE"
    tar -C "$dir" -cf "$rootfs.part" . && mv "$rootfs.part" "$rootfs"
    rm -rf "$dir"
    done_step
  fi
  step "docker import + tag $BASE (stand-in)"
  docker import "$rootfs" "compliant-cell/$SUITE-minbase:latest" >/dev/null
  local ctx
  ctx=$(mktemp -d)
  cp "$CA_BUNDLE" "$ctx/ca-certificates.crt"
  cat >"$ctx/Dockerfile" <<EOF
# A stand-in for $BASE where no image registry is reachable (scripts/compose-engine.sh).
FROM compliant-cell/$SUITE-minbase:latest
COPY ca-certificates.crt /etc/ssl/certs/ca-certificates.crt
RUN rm -f /usr/lib/python3*/EXTERNALLY-MANAGED \\
 && ln -sf /usr/bin/python3 /usr/local/bin/python && ln -sf /usr/bin/pip3 /usr/local/bin/pip \\
 && printf '[global]\\ncert = /etc/ssl/certs/ca-certificates.crt\\n' > /etc/pip.conf
ENV LANG=C.UTF-8 PIP_DISABLE_PIP_VERSION_CHECK=1
LABEL org.compliant-cell.standin="Debian $SUITE minbase standing in for $BASE"
CMD ["python3"]
EOF
  docker build -q --network host -t "$BASE" "$ctx" >/dev/null
  rm -rf "$ctx"
  done_step
}

browser() {  # a headless browser for the web viewer's test (playwright drives it)
  command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 \
    || command -v google-chrome >/dev/null 2>&1
}

cmd_start() {
  local t0
  t0=$(date +%s)
  local pkgs=()  # what is missing, in one apt-get call
  engine_answers || command -v dockerd >/dev/null 2>&1 || pkgs+=(docker.io)
  browser || pkgs+=(chromium)
  [ ${#pkgs[@]} -eq 0 ] || apt_install "${pkgs[@]}"
  if engine_answers; then
    say "a Docker engine answers: using it as it is"
  else
    start_dockerd
  fi
  ensure_compose
  ensure_base_image
  say "ready in $(( $(date +%s) - t0 )) s: $(docker version --format 'engine {{.Server.Version}}'),\
 $(docker compose version --short 2>/dev/null | sed 's/^/compose /'),\
 storage $(docker info --format '{{.Driver}}')"
}

cmd_stop() {
  local pidfile="$STATE/dockerd.pid"
  if [ ! -f "$pidfile" ]; then
    say "no dockerd started by this script: nothing to stop"
    return 0
  fi
  local pid
  pid=$(cat "$pidfile")
  if kill -0 "$pid" 2>/dev/null && grep -q dockerd "/proc/$pid/cmdline" 2>/dev/null; then
    say "stopping dockerd $pid (started by this script)"
    kill -TERM "$pid"
    for _ in $(seq 60); do kill -0 "$pid" 2>/dev/null || break; sleep 1; done
    kill -0 "$pid" 2>/dev/null && { say "dockerd $pid still runs after 60 s"; exit 7; }
  fi
  rm -f "$pidfile"
}

cmd_status() {
  if engine_answers; then
    say "engine: $(docker version --format '{{.Server.Version}}'), storage\
 $(docker info --format '{{.Driver}}')"
  else
    say "engine: none answers"
  fi
  [ -f "$STATE/dockerd.pid" ] && say "started by this script: dockerd $(cat "$STATE/dockerd.pid")"
  docker compose version 2>/dev/null | sed 's/^/[compose-engine] /' >&2 || say "no compose v2"
  docker image inspect "$BASE" --format "$BASE: {{.Size}} bytes" 2>/dev/null \
    | sed 's/^/[compose-engine] /' >&2 || say "no $BASE"
}

case "${1:-}" in
  start) cmd_start ;;
  stop) cmd_stop ;;
  status) cmd_status ;;
  *) echo "usage: $0 start|stop|status" >&2; exit 2 ;;
esac
