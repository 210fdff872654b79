#!/usr/bin/env bash
# Install the Debian packages listed in debian-packages.txt that are missing.
# Idempotent: prints nothing and exits 0 when everything is present.
# --versions: install nothing; print the installed version of each listed package (CI logs it, so
# that drift in Debian's packages shows beside the Python lock).
# A line "PACKAGE command=CMD" counts as present when CMD is on PATH from any source (e.g. npm,
# which NodeSource's nodejs package brings without Debian's npm package, and which conflict).
set -euo pipefail
list=${ALLEGRO_DEBIAN_PACKAGES:-"$(dirname "$0")/debian-packages.txt"}   # the variable: tests
mapfile -t lines < <(sed -e 's/#.*//' -e '/^[[:space:]]*$/d' "$list")
wanted=() commands=()
for line in "${lines[@]}"; do
  read -r pkg opt _ <<<"$line"
  wanted+=("$pkg"); commands+=("${opt#command=}")
done
if [[ ${1:-} == --versions ]]; then
  echo "Debian packages ($(. /etc/os-release && echo "$PRETTY_NAME"), kernel $(uname -r)):"
  for i in "${!wanted[@]}"; do
    p=${wanted[$i]} c=${commands[$i]}
    v=$(dpkg-query -W -f='${Version}' "$p" 2>/dev/null || true)
    [[ -n $v || -z $c ]] || v="$(command -v "$c" >/dev/null && echo "(not the package; $c $("$c" --version 2>/dev/null | head -n1))")"
    printf '  %-20s %s\n' "$p" "${v:-not installed}"
  done
  exit 0
fi
missing=()
for i in "${!wanted[@]}"; do
  p=${wanted[$i]} c=${commands[$i]}
  [[ -n $c ]] && command -v "$c" >/dev/null && continue
  status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
  [[ "$status" == "install ok installed" ]] || missing+=("$p")
done
[[ ${#missing[@]} -eq 0 ]] && exit 0
echo "setup: installing Debian packages: ${missing[*]}" >&2
if [[ $(id -u) -ne 0 ]]; then
  if command -v sudo >/dev/null; then SUDO=sudo; else
    echo "setup: not root and no sudo; install as root: apt-get install ${missing[*]}" >&2; exit 1; fi
else SUDO=; fi
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
