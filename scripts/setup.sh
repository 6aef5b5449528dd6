#!/usr/bin/env bash
# Set up nesy-maniskill from nothing: a Vulkan driver that can render on CPU, a venv,
# the CPU torch build (unless NESY_TORCH=cuda), and the package itself.
#
# Why each step:
#   * SAPIEN renders through Vulkan. With no GPU, Mesa's lavapipe >= 24.3 is needed;
#     Debian 12 ships 22.x, so on bookworm we take mesa-vulkan-drivers from backports.
#   * torch==2.13.0 is pinned so pip takes the CPU build instead of a multi-GB CUDA one.
#   * numpy<2 because mplib 0.1.1 (pinned by mani-skill 3.0.1) segfaults with numpy 2.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${NESY_VENV:-$root/.venv}"
python="${PYTHON:-python3}"

have_vulkan_renderer() {
  command -v vulkaninfo >/dev/null 2>&1 && vulkaninfo --summary 2>/dev/null | grep -q "deviceName"
}

lavapipe_ok() {
  # dpkg version of the installed mesa-vulkan-drivers, if any, must be >= 24.3
  local v
  v="$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true)"
  [ -n "$v" ] && dpkg --compare-versions "$v" ge "24.3"
}

install_vulkan() {
  if lavapipe_ok; then
    echo "[setup] mesa-vulkan-drivers $(dpkg-query -W -f='${Version}' mesa-vulkan-drivers) is recent enough"
    return
  fi
  if command -v nvidia-smi >/dev/null 2>&1 && have_vulkan_renderer; then
    echo "[setup] a Vulkan GPU driver is present; skipping lavapipe"
    return
  fi
  if [ "$(id -u)" != "0" ]; then
    echo "[setup] SAPIEN needs a Vulkan driver. As root, install Mesa lavapipe >= 24.3:" >&2
    echo "        (Debian 12) add bookworm-backports to apt, then" >&2
    echo "        apt-get install -t bookworm-backports mesa-vulkan-drivers libvulkan1 vulkan-tools" >&2
    return
  fi
  . /etc/os-release
  export DEBIAN_FRONTEND=noninteractive
  if [ "${VERSION_CODENAME:-}" = "bookworm" ]; then
    if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
      echo "deb http://deb.debian.org/debian bookworm-backports main" \
        > /etc/apt/sources.list.d/bookworm-backports.list
    fi
    apt-get update -qq
    apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1 vulkan-tools
  else
    apt-get update -qq
    apt-get install -y -qq mesa-vulkan-drivers libvulkan1 vulkan-tools
  fi
}

install_vulkan

if [ ! -x "$venv/bin/python" ]; then
  echo "[setup] creating venv at $venv"
  "$python" -m venv "$venv"
fi
pip=("$venv/bin/python" -m pip install -q)
"${pip[@]}" --upgrade pip setuptools wheel >/dev/null
if [ "${NESY_TORCH:-cpu}" = "cuda" ]; then
  "${pip[@]}" "torch==2.13.0" --index-url https://download.pytorch.org/whl/cu124 || "${pip[@]}" "torch==2.13.0"
else
  "${pip[@]}" "torch==2.13.0"
fi
# dev: the tests' tools; ray: the Ray backend (--backend ray), whose tests CI runs too.
# The numpy<2 constraint goes along so no extra's resolver upgrades numpy.
"${pip[@]}" -e "$root[dev,ray]" "numpy<2"
echo "[setup] done: activate with 'source $venv/bin/activate'"
