#!/usr/bin/env bash
# Install the Debian packages listed in debian-packages.txt that are missing.
# Idempotent: prints nothing and exits 0 when everything is present.
set -euo pipefail
list="$(dirname "$0")/debian-packages.txt"
mapfile -t wanted < <(sed -e 's/#.*//' -e '/^[[:space:]]*$/d' "$list")
missing=()
for line in "${wanted[@]}"; do
  read -r p cmd <<<"$line"   # package [command whose presence counts as installed]
  [[ -n "${cmd:-}" ]] && command -v "$cmd" >/dev/null && continue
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
