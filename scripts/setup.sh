#!/usr/bin/env bash
# crl-bench set-up: the Vulkan CPU renderer (Mesa lavapipe >= 24.3), Debian's chromium (the
# leaderboard page's headless-browser test) and the Python package.
# Idempotent; safe to run again. Needs root (or sudo) for the system packages.
set -euo pipefail
cd "$(dirname "$0")/.."

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else SUDO=""; fi
fi

APT_UPDATED=0
apt_update() {
  # apt-get update, once per set-up
  if [ "$APT_UPDATED" -eq 0 ]; then $SUDO apt-get update -q; APT_UPDATED=1; fi
}

mesa_ok() {
  # true when mesa-vulkan-drivers >= 24.3 is installed
  local v
  v=$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true)
  [ -n "$v" ] && dpkg --compare-versions "$v" ge 24.3
}

debian_mirror() {
  # The first Debian archive URI in the apt sources (one-line or deb822 .sources), not the security one.
  local uri
  uri=$( { grep -hsE '^[[:space:]]*deb[[:space:]]' /etc/apt/sources.list /etc/apt/sources.list.d/*.list \
             | grep -v 'security' | sed -E 's/^[[:space:]]*deb[[:space:]]+(\[[^]]*\][[:space:]]+)?([^[:space:]]+).*/\2/';
           grep -hsE '^URIs:' /etc/apt/sources.list.d/*.sources | grep -v 'security' | awk '{print $2}'; } \
         | grep -m1 -E '^(https?|file)://' || true)
  echo "${uri:-http://deb.debian.org/debian}"
}

install_renderer() {
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "setup: no apt-get; install Mesa's Vulkan drivers >= 24.3 (lavapipe) by hand" >&2
    return 0
  fi
  if mesa_ok && dpkg-query -W libvulkan1 libegl1 libegl-mesa0 >/dev/null 2>&1; then
    echo "setup: mesa-vulkan-drivers $(dpkg-query -W -f='${Version}' mesa-vulkan-drivers) already installed"
    return 0
  fi
  . /etc/os-release
  export DEBIAN_FRONTEND=noninteractive
  if [ "${VERSION_CODENAME:-}" = "bookworm" ]; then
    # Debian 12 ships Mesa 22.3, too old for SAPIEN: take 25.x from bookworm-backports.
    if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
      # the machine's own Debian mirror (a local mirror stays in use), deb.debian.org if none is named
      local mirror
      mirror=$(debian_mirror)
      echo "setup: adding bookworm-backports from $mirror"
      echo "deb $mirror bookworm-backports main" | $SUDO tee /etc/apt/sources.list.d/bookworm-backports.list >/dev/null
    fi
    apt_update
    # (EGL + llvmpipe: MiniWorld's headless OpenGL, the peer simulator of benchmarks/env_speed.py)
    $SUDO apt-get install -y -q -t bookworm-backports mesa-vulkan-drivers libvulkan1 libegl1 libegl-mesa0 \
      libgl1-mesa-dri
  else
    apt_update
    $SUDO apt-get install -y -q mesa-vulkan-drivers libvulkan1 libegl1 libegl-mesa0 libgl1-mesa-dri
  fi
  if ! mesa_ok; then
    echo "setup: mesa-vulkan-drivers is older than 24.3; SAPIEN will not render on the CPU" >&2
    exit 1
  fi
}

install_browser() {
  # Debian's chromium, headless, for tests/leaderboard/test_page_browser.py (driven over the DevTools
  # pipe; no browser download, no Python package). Without recommends: 25 packages, ~113 MB download,
  # ~414 MB installed, ~25 s; with them it would pull ~115 desktop packages (upower, printing, ...).
  if command -v chromium >/dev/null 2>&1; then
    echo "setup: chromium $(dpkg-query -W -f='${Version}' chromium 2>/dev/null || echo '(not from apt)') already installed"
    return 0
  fi
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "setup: no apt-get; install Chromium by hand, or the leaderboard page's browser test is skipped (under CI it fails)" >&2
    return 0
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt_update
  $SUDO apt-get install -y -q --no-install-recommends chromium
}

install_renderer
install_browser
PY=${PYTHON:-python3}
# exact versions from constraints.txt (the tested set); pyproject.toml itself keeps ranges
$PY -m pip install -q -e ".[test]" -c constraints.txt
crl-bench doctor
