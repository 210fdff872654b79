"""make install / uninstall / deb (tools/allegro_tools/deploy/install.sh) into temporary trees.

Two installs: one into a DESTDIR with the default PREFIX (the packaging case: checks the tree,
that no staging path leaks into any installed file, and uninstall), one into a temporary PREFIX
without DESTDIR so that every path in the units exists and `systemd-analyze verify` can check
them for real. Both skip the Python dependencies (VENV_DEPS=0: no 400 MB download in a unit test);
the project's own wheel is built and installed for real. SYSTEM_ACTIVATE=0 keeps them away from
the machine's systemd.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from allegro_lcm import lcmt_allegro_control

REPO = Path(__file__).resolve().parents[2]
INSTALL = REPO / "tools" / "allegro_tools" / "deploy" / "install.sh"
BUILD = REPO / "build"
UNITS = ["allegro-cdscms.target", "allegro-can-setup.service", "allegro-fw.service", "allegro-recorder.service",
         "allegro-log-rotate.service", "allegro-log-rotate.timer", "allegro-planner.path", "allegro-planner.service"]
FW_BUILT = (BUILD / "firmware" / "allegro-fw").exists()

# without a built firmware the install is made without allegro-fw, and the tests check that (FW_BUILT)
pytestmark = pytest.mark.slow


def run_install(tmp: Path, command: str, **env: str) -> subprocess.CompletedProcess:
    full = os.environ | {"SYSTEM_ACTIVATE": "0", "VENV_DEPS": "0", "OUTDIR": str(tmp / "out"), "BUILD": str(BUILD),
                         "PYTHON": sys.executable} | env
    return subprocess.run([str(INSTALL), command], env=full, capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def staged(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("destdir")
    result = run_install(tmp, "install", DESTDIR=str(tmp / "root"))
    assert result.returncode == 0, result.stderr
    return tmp, tmp / "root", result


def wheel_of(staged) -> str:
    [wheel] = (staged[0] / "out" / "dist").glob("allegro_cdscms-*.whl")
    return str(wheel)


@pytest.fixture(scope="module")
def prefixed(tmp_path_factory, staged):
    tmp = tmp_path_factory.mktemp("prefix")
    result = run_install(tmp, "install", PREFIX=str(tmp / "usr"), SYSCONFDIR=str(tmp / "etc"), WHEEL=wheel_of(staged))
    assert result.returncode == 0, result.stderr
    return tmp, result


def test_tree(staged):
    _, root, result = staged
    usr = root / "usr" / "local"
    for path in [
        "lib/allegro-cdscms/venv/bin/python", "libexec/allegro-cdscms/allegro-can-setup",
"share/allegro-cdscms/lcm/lcmt_signed_setpoint.lcm",
        "share/allegro-cdscms/lcm/lcmt_allegro_setpoint.lcm", "share/doc/allegro-cdscms/README.md",
        "lib/sysusers.d/allegro-cdscms.conf", "lib/tmpfiles.d/allegro-cdscms.conf",
        "share/allegro-cdscms/install-manifest.txt", "share/allegro-cdscms/experiments/apple1.toml",
    ] + [f"lib/systemd/system/{u}" for u in UNITS]:
        assert (usr / path).exists(), path
    for conf in ["can.env", "recorder.toml", "planner.toml", "allegro-fw.toml"]:
        assert (root / "etc" / "allegro-cdscms" / conf).is_file(), conf
    assert os.access(usr / "libexec/allegro-cdscms/allegro-can-setup", os.X_OK)
    assert (usr / "bin" / "allegro-fw").exists() == FW_BUILT
    if not FW_BUILT:
        assert "allegro-fw not built" in result.stderr
    # every console script of the project is linked into bin/ and points into the venv
    code = 'import importlib.metadata as m; print(*(e.name for e in m.distribution("allegro-cdscms").entry_points))'
    venv_python = usr / "lib/allegro-cdscms/venv/bin/python"
    scripts = set(subprocess.run([str(venv_python), "-I", "-B", "-c", code], capture_output=True, text=True).stdout.split())
    assert {"allegro-auth", "allegro-log-rotate", "allegro-queue", "allegro-hand-safe-stop", "allegro-can",
            "allegro-log", "cdscms"} <= scripts
    for s in scripts:
        link = usr / "bin" / s
        assert link.is_symlink() and os.readlink(link) == f"/usr/local/lib/allegro-cdscms/venv/bin/{s}", s
        assert (usr / "lib/allegro-cdscms/venv/bin" / s).is_file(), s


def test_installed_planner_finds_the_builtin_experiments(staged):
    """`allegro-queue submit apple1` runs `cdscms execute apple1`: the installed planner must find
    the built-in experiment files without the checkout."""
    _, root, _ = staged
    venv_python = root / "usr/local/lib/allegro-cdscms/venv/bin/python"
    # the planner's load_experiment reads files through read_experiment_file (numpy is not in this
    # test venv: it is installed --no-deps)
    code = ("from cdscms.experiment_file import EXPERIMENTS_DIR as d, read_experiment_file as f; "
            "print(d); print(f('apple3')[1]['name'])")
    out = subprocess.run([str(venv_python), "-I", "-B", "-c", code], capture_output=True, text=True, cwd="/")
    assert out.returncode == 0, out.stderr
    where, name = out.stdout.split()
    assert where == str(root / "usr/local/share/allegro-cdscms/experiments") and name == "apple3"


def test_the_wheel_carries_the_lcm_types_and_their_sources(staged):
    """The LCM types come in the wheel (package allegro_lcm), not from the checkout's build/."""
    _, root, _ = staged
    venv_python = root / "usr/local/lib/allegro-cdscms/venv/bin/python"
    code = ("import allegro_lcm, pathlib; from allegro_lcm import lcmt_allegro_control as c; "
            "p = pathlib.Path(allegro_lcm.__file__).parent; print(p); print(c.COMMAND_ARM); "
            "print((p / 'lcm' / 'lcmt_allegro_control.lcm').is_file())")
    out = subprocess.run([str(venv_python), "-I", "-B", "-c", code], capture_output=True, text=True, cwd="/")
    assert out.returncode == 0, out.stderr
    where, arm, source = out.stdout.split()
    assert where.startswith(str(root / "usr/local/lib/allegro-cdscms/venv")), where
    assert int(arm) == lcmt_allegro_control.COMMAND_ARM and source == "True"


def test_no_staging_path_leaks_into_installed_files(staged):
    _, root, _ = staged
    needle = str(root).encode()
    leaks = [p for p in root.rglob("*") if p.is_file() and not p.is_symlink() and needle in p.read_bytes()]
    assert leaks == []
    shebang = (root / "usr/local/lib/allegro-cdscms/venv/bin/allegro-auth").read_text().splitlines()[0]
    assert shebang == "#!/usr/local/lib/allegro-cdscms/venv/bin/python"


def test_units_have_install_paths(staged):
    _, root, _ = staged
    unit = (root / "usr/local/lib/systemd/system/allegro-fw.service").read_text()
    assert "ExecStart=/usr/local/bin/allegro-fw --config /etc/allegro-cdscms/allegro-fw.toml" in unit
    assert re.search(r"@[A-Z_]+@", unit) is None
    notifies = FW_BUILT and b"READY=1" in (BUILD / "firmware" / "allegro-fw").read_bytes()
    assert ("Type=notify\n" in unit and "WatchdogSec=1s\n" in unit) == notifies
    assert ("Type=exec\n" in unit and "WatchdogSec=0\n" in unit) == (not notifies)
    for key in ["User=allegro", "LimitMEMLOCK=infinity", "CPUSchedulingPolicy=fifo",
                "OOMScoreAdjust=-900", "Environment=CAN_INTERFACE=can0 ",
                "ExecStopPost=-/usr/local/bin/allegro-hand-safe-stop --interface ${CAN_INTERFACE}",
                "Restart=on-failure", "NoNewPrivileges=yes", "CapabilityBoundingSet=\n"]:
        assert key in unit, key
    assert "--arm" not in unit  # a (re)start never arms the hand
    assert "\nCPUAffinity=" not in unit   # the loop picks its own CPU and moves the other threads off it
    units = root / "usr/local/lib/systemd/system"
    recorder = (units / "allegro-recorder.service").read_text()
    for key in ["Type=notify\n", "NotifyAccess=main\n", "WatchdogSec=30s\n"]:
        assert key in recorder, key
    can = (units / "allegro-can-setup.service").read_text()
    for key in ["BindsTo=sys-subsystem-net-devices-can0.device\n", "After=network-pre.target sys-subsystem-net-devices-can0.device\n",
                "WantedBy=allegro-cdscms.target sys-subsystem-net-devices-can0.device\n", "CAN_UNIT_INTERFACE=can0\n"]:
        assert key in can, key
    assert "Also=allegro-can-setup.service allegro-fw.service\n" in (units / "allegro-cdscms.target").read_text()
    assert "CAN_INTERFACE=can0\n" in (root / "etc/allegro-cdscms/can.env").read_text()


def test_installed_firmware_config_gives_the_loop_its_own_cpu(staged):
    """As installed: SCHED_FIFO 80 and realtime.cpu = "auto", otherwise the documented default;
    allegro-fw reads it so."""
    _, root, _ = staged
    installed = (root / "etc/allegro-cdscms/allegro-fw.toml").read_text()
    default = (REPO / "firmware/config/allegro_v4_right.toml").read_text()
    changed = [(a, b) for a, b in zip(default.splitlines(), installed.splitlines()) if a != b]
    assert len(default.splitlines()) == len(installed.splitlines()) and len(changed) == 3, changed
    assert re.search(r'^sched_fifo_priority = 80 ', installed, re.M) and re.search(r'^cpu = "auto" ', installed, re.M)
    if not FW_BUILT:
        pytest.fail("needs the built firmware: make build")
    out = subprocess.run([str(BUILD / "firmware" / "allegro-fw"), "--config", str(root / "etc/allegro-cdscms/allegro-fw.toml"),
                          "--print-config"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "realtime          priority 80, cpu auto, mlockall yes" in out.stdout


def test_installed_venv_runs_the_tools(staged, prefixed):
    tmp, _ = prefixed
    usr = tmp / "usr"
    out = subprocess.run([str(usr / "bin" / "allegro-auth"), "keygen", "--key-id", "9"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.startswith("9 ")
    code = "import allegro_lcm, allegro_tools.deploy.log_rotation as r; print(allegro_lcm.lcmt_signed_setpoint.__name__, r.__file__)"
    out = subprocess.run([str(usr / "lib/allegro-cdscms/venv/bin/python"), "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    name, path = out.stdout.split()
    assert name == "lcmt_signed_setpoint" and path.startswith(str(usr / "lib/allegro-cdscms/venv"))  # not the checkout


def test_wheel_carries_every_package_and_data_file(staged):
    tmp, _, _ = staged
    [wheel] = (tmp / "out" / "dist").glob("allegro_cdscms-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    roots = {"allegro_protocol": REPO / "protocol/python/allegro_protocol", "cdscms": REPO / "planner/cdscms",
             "allegro_tools": REPO / "tools/allegro_tools"}
    missing = []
    for pkg, src in roots.items():
        for f in src.rglob("*"):
            if f.is_dir() or "__pycache__" in f.parts or f.suffix == ".pyc":
                continue
            if f.suffix == ".md" and (f.parent / "__init__.py").exists():
                continue  # a package's own notes for developers, not data it loads
            rel = f"{pkg}/{f.relative_to(src).as_posix()}"
            if rel not in names:
                missing.append(rel)
    assert missing == [], "not in the wheel (pyproject packages / package-data): " + ", ".join(missing[:20])
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    text = zipfile.ZipFile(wheel).read(entry_points).decode()
    for script in ["allegro-auth", "allegro-log-rotate", "allegro-queue", "allegro-hand-safe-stop"]:
        assert f"{script} = " in text


def test_systemd_analyze_verify(prefixed):
    if shutil.which("systemd-analyze") is None:
        pytest.fail("systemd-analyze missing: make setup installs systemd (tools/setup/debian-packages.txt)")
    tmp, _ = prefixed
    unitdir = tmp / "usr" / "lib" / "systemd" / "system"
    result = subprocess.run(["systemd-analyze", "verify", *[str(unitdir / u) for u in UNITS]],
                            capture_output=True, text=True, timeout=120)
    problems = [l for l in (result.stdout + result.stderr).splitlines() if l.strip()]
    if not FW_BUILT:  # the one expected complaint while the firmware is not built
        problems = [l for l in problems if "allegro-fw is not executable" not in l]
    assert problems == [], "\n".join(problems)
    if FW_BUILT:
        assert result.returncode == 0


def test_config_edits_survive_reinstall_and_uninstall(staged, tmp_path):
    root = staged[1]  # the last test on this tree: it uninstalls it
    conf = root / "etc/allegro-cdscms"
    (conf / "can.env").write_text("CAN_INTERFACE=can1\n")
    (conf / "setpoint-keys").write_text("1 " + "ab" * 32 + "\n")  # the operator's, not ours
    again = run_install(tmp_path, "install", DESTDIR=str(root), WHEEL=wheel_of(staged))
    assert again.returncode == 0 and "kept your /etc/allegro-cdscms/can.env" in again.stderr
    assert (conf / "can.env").read_text() == "CAN_INTERFACE=can1\n"
    assert (conf / "can.env.dist").read_text() == (REPO / "tools/allegro_tools/deploy/config/can.env").read_text().replace(
        "@CAN_INTERFACE@", "can0")
    assert 'command = ["/usr/local/bin/cdscms", "execute"]' in (conf / "planner.toml").read_text()

    gone = run_install(tmp_path, "uninstall", DESTDIR=str(root))
    assert gone.returncode == 0, gone.stderr
    assert "kept /etc/allegro-cdscms/can.env (edited)" in gone.stderr
    left = sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() or p.is_symlink())
    assert left == ["etc/allegro-cdscms/can.env", "etc/allegro-cdscms/setpoint-keys"]
    assert run_install(tmp_path, "uninstall", DESTDIR=str(root)).returncode == 1  # nothing left to remove


def test_deb_package(staged, tmp_path):
    if shutil.which("dpkg-deb") is None:
        pytest.skip("dpkg-deb: not a Debian machine")
    result = run_install(tmp_path, "deb", REQUIRE_FW="1" if FW_BUILT else "0", DEB_PYTHON=sys.executable,
                         WHEEL=wheel_of(staged))
    assert result.returncode == 0, result.stderr
    deb = Path(result.stdout.strip().splitlines()[-1])
    info = subprocess.run(["dpkg-deb", "--info", str(deb)], capture_output=True, text=True, check=True).stdout
    assert "Package: allegro-cdscms" in info and "Depends: python3 (>= 3.11)" in info
    contents = subprocess.run(["dpkg-deb", "--contents", str(deb)], capture_output=True, text=True, check=True).stdout
    for path in ["./usr/lib/systemd/system/allegro-fw.service", "./usr/lib/allegro-cdscms/venv/bin/python",
                 "./etc/allegro-cdscms/can.env", "./usr/libexec/allegro-cdscms/allegro-can-setup"]:
        assert path in contents, path
    assert ("./usr/bin/allegro-fw" in contents) == FW_BUILT
    conffiles = subprocess.run(["dpkg-deb", "--ctrl-tarfile", str(deb)], capture_output=True, check=True).stdout
    assert b"./conffiles" in conffiles or b"conffiles" in conffiles
    unit = (tmp_path / "out/deb/root/usr/lib/systemd/system/allegro-fw.service").read_text()
    assert "ExecStart=/usr/bin/allegro-fw " in unit
