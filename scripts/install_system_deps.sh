#!/usr/bin/env bash
# Installs the Debian system packages the three engines need, idempotently.
#   - libusb-1.0-0: open3d 0.20 will not import without it
#   - EGL + Mesa llvmpipe: MuJoCo offscreen rendering (MUJOCO_GL=egl)
#   - Mesa 25 from bookworm-backports: SAPIEN 3 rejects Debian 12's stock Mesa 22 lavapipe
# Run as root (CI runs as root). Re-running it when everything is present does nothing.
set -euo pipefail

say() { printf '[system-deps] %s\n' "$*"; }

if [ "$(id -u)" -ne 0 ]; then
  SUDO=sudo
else
  SUDO=
fi

STAMP_PKGS=(libusb-1.0-0 libegl1 libvulkan1 mesa-vulkan-drivers libegl-mesa0 libgl1-mesa-dri
            libglx-mesa0 libgbm1 libosmesa6 libdrm2)

mesa_version() { dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true; }

all_present() {
  for p in "${STAMP_PKGS[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || return 1
  done
  case "$(mesa_version)" in 2[5-9].*|[3-9][0-9].*) return 0 ;; *) return 1 ;; esac
}

if ! command -v apt-get >/dev/null 2>&1; then
  say "apt-get not found: this script supports Debian 12 (bookworm) only."
  say "Install by hand: libusb-1.0, EGL + Mesa llvmpipe, and Mesa >= 25 lavapipe (Vulkan) for SAPIEN."
  exit 1
fi

if all_present; then
  say "all system packages present (Mesa $(mesa_version)); nothing to do."
  exit 0
fi

SRC_DIR=/etc/apt/sources.list.d
BACKPORTS=$SRC_DIR/sgmp-bookworm-backports.sources
if ! grep -rqs "bookworm-backports" $SRC_DIR /etc/apt/sources.list 2>/dev/null; then
  if [ -f $SRC_DIR/debian.sources ]; then
    # Reuse the machine's own Debian mirror (its URIs line); only the suite changes.
    say "adding the bookworm-backports suite to $BACKPORTS (copied from debian.sources)"
    awk 'BEGIN{RS="";ORS="\n\n"} /Suites:[^\n]*bookworm( |$|\n)/ && !done {
           gsub(/Suites:[^\n]*/, "Suites: bookworm-backports"); print; done=1 }' \
      $SRC_DIR/debian.sources | $SUDO tee "$BACKPORTS" >/dev/null
  elif [ -f /etc/apt/sources.list ]; then
    uri=$(awk '$1=="deb" && $3=="bookworm" {print $2; exit}' /etc/apt/sources.list)
    say "adding bookworm-backports from $uri to /etc/apt/sources.list.d/sgmp-backports.list"
    echo "deb $uri bookworm-backports main" | $SUDO tee $SRC_DIR/sgmp-backports.list >/dev/null
  else
    say "no Debian apt source found to copy; add bookworm-backports by hand"; exit 1
  fi
else
  say "bookworm-backports already configured"
fi

say "apt-get update"
$SUDO apt-get update -qq
export DEBIAN_FRONTEND=noninteractive
say "installing libusb, EGL and Vulkan loaders"
$SUDO apt-get install -y -qq --no-install-recommends libusb-1.0-0 libegl1 libvulkan1 >/dev/null
say "installing Mesa 25 from bookworm-backports (lavapipe for SAPIEN, llvmpipe EGL for MuJoCo)"
$SUDO apt-get install -y -qq --no-install-recommends -t bookworm-backports \
  mesa-vulkan-drivers libegl-mesa0 libgl1-mesa-dri libglx-mesa0 libgbm1 libosmesa6 libdrm2 >/dev/null
say "done: Mesa $(mesa_version)"
