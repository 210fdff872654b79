#!/usr/bin/env bash
# Install or uninstall allegro-cdscms on the robot PC (make install / make uninstall / make deb).
#
#   tools/allegro_tools/deploy/install.sh install     install from a built checkout (make build first)
#   tools/allegro_tools/deploy/install.sh deb         build OUTDIR/deb/allegro-cdscms_<version>_<arch>.deb (PREFIX=/usr)
#   tools/allegro_tools/deploy/install.sh uninstall   remove what install put there (keeps edited configuration,
#                                       keys and recordings)
#
# Environment (the Makefile passes its variables through):
#   PREFIX=/usr/local      programs, venv, units (PREFIX/lib/systemd/system), docs
#   DESTDIR=               staging root (packaging); nothing outside it is touched then
#   SYSCONFDIR=/etc        configuration goes to SYSCONFDIR/allegro-cdscms
#   SYSTEMD_UNITDIR=PREFIX/lib/systemd/system
#   BUILD=build            the checkout's build directory (allegro-fw, lcm-gen output)
#   OUTDIR=BUILD           where the wheel (OUTDIR/dist) and the package (OUTDIR/deb) are made
#   PYTHON=python3         interpreter of the new venv (>= 3.11)
#   VENV_DEPS=1            install the dependencies at the versions and hashes of
#                          tools/setup/requirements.lock (the same as the checkout's .venv);
#                          0: install the project without its dependencies (tests, offline checks)
#   DEB_COMPRESSION=gzip   dpkg-deb -Z (xz: smaller, much slower)
#   WHEEL=                 install this allegro_cdscms wheel instead of building one
#   PIP_ARGS=              extra pip arguments (e.g. --no-index --find-links wheels/)
#   BUILD_PYTHON=.venv/bin/python  builds the wheel without build isolation (the checkout's venv
#                          has setuptools/wheel from make setup), so a build needs no network
#   FW_RT_PRIORITY=80      realtime.sched_fifo_priority of the installed allegro-fw.toml (0..90)
#   FW_LOOP_CPU=auto       realtime.cpu of the installed allegro-fw.toml: auto = the lowest isolated
#                          CPU, else the highest the service may use, chosen at each start on the
#                          machine it runs on (allegro-fw moves its other threads off it); N; -1 none
#   CAN_INTERFACE=can0     the hand's SocketCAN interface: allegro-can-setup.service is bound to
#                          its device (follows the adapter), and can.env names it
#   FW_NOTIFY=auto         yes: Type=notify + WatchdogSec=1s; no: Type=exec, no watchdog; auto: yes
#                          when the built allegro-fw sends READY=1 (sd_notify)
#   REQUIRE_FW=0           1: fail when BUILD/firmware/allegro-fw is missing (deb: default 1)
#   SYSTEM_ACTIVATE=auto   0: never run systemd-sysusers/-tmpfiles/systemctl (tests)
#
# Layout installed (paths without DESTDIR):
#   PREFIX/bin/allegro-fw                      firmware (from BUILD/firmware)
#   PREFIX/bin/<script>                        -> PREFIX/lib/allegro-cdscms/venv/bin/<script>
#   PREFIX/lib/allegro-cdscms/venv             Python tools, planner, generated allegro_lcm types
#   PREFIX/libexec/allegro-cdscms/             allegro-can-setup
#   PREFIX/share/allegro-cdscms/lcm/*.lcm      LCM type sources; PREFIX/include/allegro_lcm/*.hpp
#   PREFIX/share/allegro-cdscms/experiments    the built-in experiment files (planner/experiments)
#   PREFIX/share/doc/allegro-cdscms/README.md  deployment guide
#   SYSTEMD_UNITDIR/allegro-*.{service,path,timer,target}, PREFIX/lib/{sysusers,tmpfiles}.d/
#   SYSCONFDIR/allegro-cdscms/                 allegro-fw.toml (+ hand model), can.env,
#                                              recorder.toml, planner.toml
#   PREFIX/share/allegro-cdscms/install-manifest.txt   what uninstall removes
set -euo pipefail

# this component's folder (tools/allegro_tools/deploy: the units, the configuration, the CAN set-up)
# and the checkout it belongs to
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../../.." && pwd)
PREFIX=${PREFIX:-/usr/local}
DESTDIR=${DESTDIR:-}
SYSCONFDIR=${SYSCONFDIR:-/etc}
SYSTEMD_UNITDIR=${SYSTEMD_UNITDIR:-$PREFIX/lib/systemd/system}
BUILD=${BUILD:-$ROOT/build}
OUTDIR=${OUTDIR:-$BUILD}
PYTHON=${PYTHON:-python3}
VENV_DEPS=${VENV_DEPS:-1}
PIP_ARGS=${PIP_ARGS:-}
BUILD_PYTHON=${BUILD_PYTHON:-$ROOT/.venv/bin/python}
FW_RT_PRIORITY=${FW_RT_PRIORITY:-80}
FW_LOOP_CPU=${FW_LOOP_CPU:-auto}
[[ "$FW_RT_PRIORITY" =~ ^[0-9]+$ ]] && (( FW_RT_PRIORITY <= 90 )) \
  || { echo "install.sh: FW_RT_PRIORITY must be 0..90, got $FW_RT_PRIORITY" >&2; exit 2; }
[[ "$FW_LOOP_CPU" == auto || "$FW_LOOP_CPU" =~ ^(-1|[0-9]+)$ ]] \
  || { echo "install.sh: FW_LOOP_CPU must be auto, -1 or a CPU number, got $FW_LOOP_CPU" >&2; exit 2; }
CAN_INTERFACE=${CAN_INTERFACE:-can0}
[[ "$CAN_INTERFACE" =~ ^[A-Za-z0-9_.-]{1,15}$ ]] || { echo "install.sh: bad CAN_INTERFACE: $CAN_INTERFACE" >&2; exit 2; }
REQUIRE_FW=${REQUIRE_FW:-}

[[ "$BUILD" = /* ]] || BUILD="$ROOT/$BUILD"
[[ "$OUTDIR" = /* ]] || OUTDIR="$ROOT/$OUTDIR"
[[ "$PREFIX" = /* ]] || { echo "install.sh: PREFIX must be absolute, got $PREFIX" >&2; exit 2; }
[[ "$SYSCONFDIR" = /* ]] || { echo "install.sh: SYSCONFDIR must be absolute" >&2; exit 2; }
if [[ -n "$DESTDIR" ]]; then DESTDIR=$(mkdir -p "$DESTDIR" && cd "$DESTDIR" && pwd); fi

BINDIR=$PREFIX/bin
LIBDIR=$PREFIX/lib/allegro-cdscms
VENV=$LIBDIR/venv
LIBEXECDIR=$PREFIX/libexec/allegro-cdscms
DATADIR=$PREFIX/share/allegro-cdscms
DOCDIR=$PREFIX/share/doc/allegro-cdscms
CONFDIR=$SYSCONFDIR/allegro-cdscms
MANIFEST=$DATADIR/install-manifest.txt
UNITS=(allegro-cdscms.target allegro-can-setup.service allegro-fw.service allegro-recorder.service
       allegro-log-rotate.service allegro-log-rotate.timer allegro-planner.path allegro-planner.service)

log() { echo "install.sh: $*" >&2; }
die() { log "$*"; exit 1; }
# sysusers, tmpfiles, daemon-reload, enable/disable: only on the machine itself, as root, under
# a running systemd, and not when SYSTEM_ACTIVATE=0 (tests install into a temporary PREFIX)
SYSTEM_ACTIVATE=${SYSTEM_ACTIVATE:-auto}
live_system() { [[ "$SYSTEM_ACTIVATE" != 0 && -z "$DESTDIR" && $(id -u) -eq 0 && -d /run/systemd/system ]]; }

manifest_entries=()
# put FILE at DEST (path without DESTDIR) with MODE; records it in the manifest
put() {
  local src=$1 dest=$2 mode=$3
  install -D -m "$mode" "$src" "$DESTDIR$dest"
  manifest_entries+=("file $dest")
}
# configuration: never overwrite an operator's edits; a changed default lands beside it as .dist
put_config() {
  local src=$1 dest=$2
  local target=$DESTDIR$dest
  if [[ -e "$target" ]] && ! cmp -s "$src" "$target"; then
    install -D -m 0644 "$src" "$target.dist"
    log "kept your $dest; the new default is $dest.dist (diff them)"
  else
    install -D -m 0644 "$src" "$target"
  fi
  manifest_entries+=("config $dest $(sha256sum <"$src" | cut -d' ' -f1)")
}
# systemd unit with the install paths filled in
put_unit() {
  local src=$1 dest=$2 tmp
  tmp=$(mktemp)
  sed -e "s|@BINDIR@|$BINDIR|g" -e "s|@LIBEXECDIR@|$LIBEXECDIR|g" -e "s|@SYSCONFDIR@|$SYSCONFDIR|g" \
      -e "s|@DOCDIR@|$DOCDIR|g" \
      -e "s|@FW_SERVICE_TYPE@|$FW_SERVICE_TYPE|g" -e "s|@FW_WATCHDOG_SEC@|$FW_WATCHDOG_SEC|g" \
      -e "s|@CAN_INTERFACE@|$CAN_INTERFACE|g" "$src" >"$tmp"
  if grep -q '@[A-Z_]*@' "$tmp"; then rm -f "$tmp"; die "unfilled placeholder in $src"; fi
  put "$tmp" "$dest" 0644
  rm -f "$tmp"
}

build_wheel() {
  # from a copy holding only what the wheel is built from: keeps setuptools' build/ and
  # egg-info out of the checkout (whose build/ is ours)
  local src
  src=$(mktemp -d)
  cp "$ROOT/pyproject.toml" "$ROOT/README.md" "$ROOT/LICENSE" "$src/"
  mkdir -p "$src/protocol/python" "$src/tools" "$src/planner"
  cp -r "$ROOT/protocol/python/allegro_protocol" "$ROOT/protocol/python/allegro_lcm" "$src/protocol/python/"
  cp "$ROOT/setup.py" "$src/"
  cp -r "$ROOT/tools/allegro_tools" "$src/tools/"
  cp -r "$ROOT/planner/cdscms" "$src/planner/"
  cp -r "$ROOT/planner/experiments" "$src/planner/"   # the wheel's data-files (pyproject.toml)
  find "$src" -name __pycache__ -prune -exec rm -rf {} +
  rm -rf "$OUTDIR/dist" && mkdir -p "$OUTDIR/dist"
  # shellcheck disable=SC2086
  [[ -x "$BUILD_PYTHON" ]] || die "no $BUILD_PYTHON to build the wheel with (run make setup, or set BUILD_PYTHON)"
  # without the core's bindings (allegro_core_py: native simulation runs, not the robot's job)
  ALLEGRO_CORE_PY=skip "$BUILD_PYTHON" -m pip wheel -q --disable-pip-version-check --no-deps --no-build-isolation $PIP_ARGS \
    -w "$OUTDIR/dist" "$src" >&2 || die "pip wheel failed (BUILD_PYTHON needs setuptools>=68 and wheel: make setup)"
  rm -rf "$src"
  ls "$OUTDIR"/dist/allegro_cdscms-*.whl
}

make_venv() {
  rm -rf "$DESTDIR$VENV"
  "$PYTHON" -m venv "$DESTDIR$VENV" || die "cannot create a venv with $PYTHON (Debian: apt install python3-venv)"
}

install_venv() {
  local wheel=$1 venv=$DESTDIR$VENV
  if [[ "$VENV_DEPS" == 1 ]]; then
    # exactly the locked versions, hash-checked: the robot PC runs what CI tested
    # shellcheck disable=SC2086
    "$venv/bin/python" -m pip install -q --disable-pip-version-check --require-hashes --no-deps $PIP_ARGS \
      -r "$ROOT/tools/setup/requirements.lock" >&2 \
      || die "pip install of tools/setup/requirements.lock into $VENV failed (network? PIP_ARGS='--no-index --find-links DIR' installs offline)"
  fi
  # shellcheck disable=SC2086
  "$venv/bin/python" -m pip install -q --disable-pip-version-check --no-deps $PIP_ARGS "$wheel" >&2 \
    || die "pip install into $VENV failed (network? PIP_ARGS='--no-index --find-links DIR' installs offline)"
  find "$venv" -name __pycache__ -prune -exec rm -rf {} +
  # the venv was created at DESTDIR/...; make its scripts refer to the final location
  if [[ -n "$DESTDIR" ]]; then
    grep -rlI --null -F "$DESTDIR$VENV" "$venv" | xargs -0 -r sed -i "s|$DESTDIR$VENV|$VENV|g"
  fi
  manifest_entries+=("tree $VENV")
}

do_install() {
  "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))' || die "$PYTHON is older than 3.11"

  # firmware
  if [[ -x "$BUILD/firmware/allegro-fw" ]]; then
    put "$BUILD/firmware/allegro-fw" "$BINDIR/allegro-fw" 0755
  elif [[ "${REQUIRE_FW:-0}" == 1 ]]; then
    die "no $BUILD/firmware/allegro-fw: run 'make build' first"
  else
    log "warning: $BUILD/firmware/allegro-fw not built; allegro-fw.service cannot start until it is installed"
  fi

  # Type=notify + WatchdogSec only for a firmware that notifies systemd (else the start would
  # time out); FW_NOTIFY=yes|no overrides the check
  local notify=${FW_NOTIFY:-auto}
  if [[ "$notify" == auto ]]; then
    notify=no
    [[ -x "$BUILD/firmware/allegro-fw" ]] && grep -q -a -F 'READY=1' "$BUILD/firmware/allegro-fw" && notify=yes
  fi
  if [[ "$notify" == yes ]]; then
    FW_SERVICE_TYPE=notify FW_WATCHDOG_SEC=1s
  else
    FW_SERVICE_TYPE=exec FW_WATCHDOG_SEC=0
    log "warning: allegro-fw does not notify systemd (no READY=1): allegro-fw.service gets Type=exec and no watchdog"
  fi

  # Python side in its own venv, console scripts linked into PREFIX/bin
  local wheel
  make_venv
  if [[ -n "${WHEEL:-}" ]]; then wheel=$WHEEL; else wheel=$(build_wheel); fi
  install_venv "$wheel"
  local scripts
  # -I: not the checkout's (possibly stale) egg-info in the current directory; -B: no staging paths in .pyc
  scripts=$("$DESTDIR$VENV/bin/python" -I -B - <<'EOF'
import importlib.metadata as m
print(" ".join(sorted(ep.name for ep in m.distribution("allegro-cdscms").entry_points if ep.group == "console_scripts")))
EOF
)
  mkdir -p "$DESTDIR$BINDIR"
  for s in $scripts; do
    ln -sfn "$VENV/bin/$s" "$DESTDIR$BINDIR/$s"
    manifest_entries+=("link $BINDIR/$s")
  done

  # LCM types; the built-in experiments (`cdscms execute apple1`, `allegro-queue submit apple1`)
  for f in "$ROOT"/protocol/lcm/*.lcm; do put "$f" "$DATADIR/lcm/$(basename "$f")" 0644; done
  for f in "$ROOT"/planner/experiments/*.toml; do put "$f" "$DATADIR/experiments/$(basename "$f")" 0644; done
  if [[ -d "$BUILD/firmware/lcm_gen/allegro_lcm" ]]; then
    for f in "$BUILD"/firmware/lcm_gen/allegro_lcm/*.hpp; do put "$f" "$PREFIX/include/allegro_lcm/$(basename "$f")" 0644; done
  fi

  # helpers, units, users, state directories, docs
  put "$HERE/allegro-can-setup" "$LIBEXECDIR/allegro-can-setup" 0755
  for u in "${UNITS[@]}"; do put_unit "$HERE/systemd/$u" "$SYSTEMD_UNITDIR/$u"; done
  put "$HERE/sysusers.d/allegro-cdscms.conf" "$PREFIX/lib/sysusers.d/allegro-cdscms.conf" 0644
  put "$HERE/tmpfiles.d/allegro-cdscms.conf" "$PREFIX/lib/tmpfiles.d/allegro-cdscms.conf" 0644
  put "$HERE/README.md" "$DOCDIR/README.md" 0644

  # configuration: the firmware's documented default, its hand model, and the deployment files
  local fw_config=$ROOT/firmware/config/allegro_v4_right.toml
  if [[ -f "$fw_config" ]]; then
    # the documented default with the robot PC's real-time settings: the loop thread on its own
    # CPU at SCHED_FIFO priority FW_RT_PRIORITY (the unit grants up to 90)
    local fw_filled cpu_value=$FW_LOOP_CPU
    [[ "$cpu_value" == auto ]] && cpu_value='"auto"'
    fw_filled=$(mktemp)
    sed -e "s|^\[realtime\]\$|[realtime]  # as installed (install.sh FW_RT_PRIORITY=$FW_RT_PRIORITY FW_LOOP_CPU=$FW_LOOP_CPU)|" \
        -e "s|^sched_fifo_priority = 0 |sched_fifo_priority = $FW_RT_PRIORITY |" \
        -e "s|^cpu = -1 |cpu = $cpu_value |" "$fw_config" >"$fw_filled"
    grep -q "^sched_fifo_priority = $FW_RT_PRIORITY " "$fw_filled" && grep -q -F "cpu = $cpu_value " "$fw_filled" \
      || { rm -f "$fw_filled"; die "cannot set [realtime] in the installed allegro-fw.toml (did the default's lines change?)"; }
    put_config "$fw_filled" "$CONFDIR/allegro-fw.toml"
    rm -f "$fw_filled"
    local model
    model=$(sed -n 's/^model_file *= *"\([^"]*\)".*/\1/p' "$fw_config" | head -n1)
    [[ -n "$model" && -f "$ROOT/firmware/config/$model" ]] && put_config "$ROOT/firmware/config/$model" "$CONFDIR/$model"
  else
    log "warning: no firmware/config/allegro_v4_right.toml in this checkout; write $CONFDIR/allegro-fw.toml yourself"
  fi
  local filled
  filled=$(mktemp)
  for f in can.env recorder.toml planner.toml; do
    sed -e "s|@BINDIR@|$BINDIR|g" -e "s|@CAN_INTERFACE@|$CAN_INTERFACE|g" "$HERE/config/$f" >"$filled"
    put_config "$filled" "$CONFDIR/$f"
  done
  rm -f "$filled"

  mkdir -p "$(dirname "$DESTDIR$MANIFEST")"
  printf '%s\n' "${manifest_entries[@]}" "file $MANIFEST" >"$DESTDIR$MANIFEST"

  if live_system; then
    systemd-sysusers "$PREFIX/lib/sysusers.d/allegro-cdscms.conf"
    systemd-tmpfiles --create "$PREFIX/lib/tmpfiles.d/allegro-cdscms.conf"
    systemctl daemon-reload
  fi
  log "installed into ${DESTDIR:-/} (PREFIX=$PREFIX). Next:"
  log "  usermod -aG allegro \$USER            # operators: submit experiments, read recordings"
  log "  check $CONFDIR/allegro-fw.toml ([realtime]: loop on its own CPU, SCHED_FIFO $FW_RT_PRIORITY) and can.env"
  log "  allegro-fw --check-rt --config $CONFDIR/allegro-fw.toml"
  log "  systemctl enable --now allegro-cdscms.target"
}

do_uninstall() {
  local manifest=$DESTDIR$MANIFEST kind path sum
  [[ -f "$manifest" ]] || die "nothing to uninstall: no $MANIFEST"
  if live_system; then
    systemctl disable --now allegro-cdscms.target "${UNITS[@]}" 2>/dev/null || true
  fi
  while read -r kind path sum; do
    case "$kind" in
      file|link) rm -f "$DESTDIR$path" ;;
      tree) [[ "$path" == "$LIBDIR"/* ]] && rm -rf "$DESTDIR$path" ;;
      config)
        if [[ -f "$DESTDIR$path" ]] && [[ "$(sha256sum <"$DESTDIR$path" | cut -d' ' -f1)" != "$sum" ]]; then
          log "kept $path (edited)"
        else
          rm -f "$DESTDIR$path"
        fi
        rm -f "$DESTDIR$path.dist" ;;
    esac
  done <"$manifest"
  # empty directories of ours only
  for d in "$LIBDIR" "$LIBEXECDIR" "$DATADIR/lcm" "$DATADIR" "$DOCDIR" "$PREFIX/include/allegro_lcm" "$CONFDIR"; do
    rmdir "$DESTDIR$d" 2>/dev/null || true
  done
  if live_system; then systemctl daemon-reload; fi
  log "uninstalled from ${DESTDIR:-/} (PREFIX=$PREFIX); recordings in /var/lib/allegro-cdscms and keys in $CONFDIR are kept"
}

# Debian package: the same tree (PREFIX=/usr) staged in BUILD/deb/root, configuration as
# conffiles, the user, state directories and daemon-reload in the maintainer scripts
do_deb() {
  local version arch stage=$OUTDIR/deb/root out
  version=$(sed -n 's/^version *= *"\([^"]*\)".*/\1/p' "$ROOT/pyproject.toml" | head -n1)
  arch=$(dpkg --print-architecture)
  rm -rf "$OUTDIR/deb"
  PREFIX=/usr SYSCONFDIR=/etc SYSTEMD_UNITDIR=/usr/lib/systemd/system DESTDIR=$stage \
    PYTHON=${DEB_PYTHON:-/usr/bin/python3} REQUIRE_FW=${REQUIRE_FW:-1} SYSTEM_ACTIVATE=0 BUILD=$BUILD \
    OUTDIR=$OUTDIR VENV_DEPS=$VENV_DEPS PIP_ARGS=$PIP_ARGS WHEEL=${WHEEL:-} FW_NOTIFY=${FW_NOTIFY:-auto} FW_RT_PRIORITY=$FW_RT_PRIORITY FW_LOOP_CPU=$FW_LOOP_CPU \
    CAN_INTERFACE=$CAN_INTERFACE "$0" install
  mkdir -p "$stage/DEBIAN"
  cat >"$stage/DEBIAN/control" <<CONTROL
Package: allegro-cdscms
Version: $version
Architecture: $arch
Maintainer: allegro-cdscms maintainers <allegro-cdscms@localhost>
Depends: python3 (>= 3.11), python3-venv, libssl3, libglib2.0-0, iproute2, can-utils, systemd
Section: science
Priority: optional
Description: Grasp-stiffness control (CDS/CMS) for the Allegro Hand V4
 SocketCAN joint-impedance firmware (allegro-fw), CDS/CMS planner, MCAP recorder and systemd
 units for a headless robot PC. See /usr/share/doc/allegro-cdscms/README.md.
CONTROL
  (cd "$stage" && find etc -type f | sed 's|^|/|' | sort) >"$stage/DEBIAN/conffiles"
  cat >"$stage/DEBIAN/postinst" <<'POSTINST'
#!/bin/sh
set -e
if [ "$1" = configure ] && [ -d /run/systemd/system ]; then
  systemd-sysusers /usr/lib/sysusers.d/allegro-cdscms.conf
  systemd-tmpfiles --create /usr/lib/tmpfiles.d/allegro-cdscms.conf
  systemctl daemon-reload
fi
POSTINST
  cat >"$stage/DEBIAN/prerm" <<'PRERM'
#!/bin/sh
set -e
if [ "$1" = remove ] && [ -d /run/systemd/system ]; then
  systemctl disable --now allegro-cdscms.target allegro-fw.service allegro-recorder.service \
    allegro-planner.path allegro-log-rotate.timer allegro-can-setup.service >/dev/null 2>&1 || true
fi
PRERM
  cat >"$stage/DEBIAN/postrm" <<'POSTRM'
#!/bin/sh
set -e
if [ -d /run/systemd/system ]; then systemctl daemon-reload || true; fi
POSTRM
  chmod 0755 "$stage/DEBIAN/postinst" "$stage/DEBIAN/prerm" "$stage/DEBIAN/postrm"
  out=$OUTDIR/deb/allegro-cdscms_${version}_${arch}.deb
  dpkg-deb --root-owner-group "-Z${DEB_COMPRESSION:-gzip}" --build "$stage" "$out" >&2
  echo "$out"
}

case "${1:-}" in
  install) do_install ;;
  uninstall) do_uninstall ;;
  deb) do_deb ;;
  *) echo "usage: $0 install|uninstall|deb (see the header of this file)" >&2; exit 2 ;;
esac
