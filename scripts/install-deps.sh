#!/bin/sh
# Installs everything xmap needs to build and test on a Debian 12 machine.
# Idempotent: packages already present are left alone. Needs root (or sudo).
set -eu

packages="
  build-essential cmake pkg-config ninja-build git
  libgit2-dev libeigen3-dev libcli11-dev libfmt-dev
  libgtest-dev libgmock-dev nlohmann-json3-dev libsimdjson-dev
  libssl-dev zlib1g-dev groff-base python3
  gnuplot-nox fonts-dejavu-core
  libopencv-dev opencv-doc visp-images-data
  libcpp-httplib-dev libbrotli-dev
  libyaml-cpp-dev iproute2 openssh-client util-linux
"

missing=""
for p in $packages; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' ||
    missing="$missing $p"
done
[ -z "$missing" ] && exit 0

SUDO=""
[ "$(id -u)" = 0 ] || SUDO=sudo
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
# shellcheck disable=SC2086
$SUDO apt-get install -y -qq --no-install-recommends $missing
