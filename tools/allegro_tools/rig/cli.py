"""allegro-rig: run a command with a real SocketCAN vcan0 and cross-process LCM.

    allegro-rig [options] -- COMMAND...

Where the kernel has CAN (a robot PC with a distribution kernel), COMMAND runs natively in a
fresh network namespace with vcan0 and an LCM multicast route on lo. Elsewhere (development and
CI machines whose kernel lacks CAN) it runs in a QEMU guest that boots a Debian kernel with the
host's root filesystem read-only and the working checkout read-write at the same paths, so the
same command line works unchanged. COMMAND's stdout and stderr stream live; its exit status is
allegro-rig's. allegro-rig's own failures exit with 125 and say why.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from . import agent, guest, image, job, kernel, native, qemu, split

EXIT_RIG_FAILED = 125  # like `env`/`docker run`: the runner failed, not the command
PROG = "allegro-rig"

EPILOG = """\
exit status: COMMAND's; 125 when the rig itself fails (the message says why, with the guest's
console lines for a boot failure); 2 for a usage error; 128+N when stopped by signal N.

examples:
  allegro-rig --prepare                       download and cache the guest kernel (make setup)
  allegro-rig -- .venv/bin/python -m pytest -m rig    rig tests, one guest boot
  allegro-rig --netns -- .venv/bin/python -m pytest -m "not rig"   LCM across processes, no CAN
  allegro-rig -- sh -c 'candump -n 1 vcan0 & sleep 1; cansend vcan0 123#DEADBEEF; wait'

environment: the command sees ALLEGRO_RIG=native|qemu|netns and ALLEGRO_RIG_CAN=<interface>
(unset in --netns mode). ALLEGRO_RIG_MODE sets the default --mode, ALLEGRO_RIG_CACHE the cache.
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[1].replace("\n", " "),
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("command", nargs=argparse.REMAINDER, metavar="-- COMMAND...",
                   help="the command and its arguments (after --)")
    where = p.add_argument_group("where the command runs")
    where.add_argument("--mode", choices=("auto", "native", "qemu"),
                       default=os.environ.get("ALLEGRO_RIG_MODE", "auto"),
                       help="auto (default): native when this kernel can open a CAN socket, else "
                            "qemu. native fails if the kernel has no CAN; qemu always boots the "
                            "guest (to check the guest path on a robot PC)")
    where.add_argument("--split", action="store_true",
                       help="where the guest is needed, run COMMAND on the host (native speed, in a "
                            "private network namespace) and only SocketCAN in the guest: COMMAND "
                            "starts the firmware there through the guest agent, the simulated hand "
                            "and the recorder reach vcan0 over slcan lines, LCM crosses a tap link "
                            "(network mode). Where the kernel has CAN this is the native rig")
    where.add_argument("--peer-line", action="store_true",
                       help="with --split: a third CAN line onto vcan0 ($ALLEGRO_RIG_CAN_PEER) for a second "
                            "host process on the bus (a test playing the firmware's part). Off by default: "
                            "the emulated guest pays a console write per frame and line")
    where.add_argument("--netns", action="store_true",
                       help="no CAN, only a fresh network namespace with lo up and a multicast "
                            "route, natively: for multi-process LCM tests, which must never use "
                            "udpm in the host's own namespace (IGMP would go out on the real NIC)")
    where.add_argument("--can-interface", default="vcan0", metavar="NAME",
                       help="name of the vcan interface to create (default: %(default)s)")
    where.add_argument("--env", action="append", default=[], metavar="NAME=VALUE",
                       help="extra environment variable for the command (repeatable)")
    where.add_argument("--workdir", type=Path, metavar="DIR",
                       help="guest only: folder exported read-write (default: the git checkout "
                            "enclosing the current directory, else the current directory); the "
                            "rest of the host is read-only in the guest")
    g = p.add_argument_group("guest (QEMU, TCG)")
    g.add_argument("--prepare", action="store_true",
                   help="download the guest kernel and build the initramfs into the cache, then "
                        "exit; without a command. In auto mode on a kernel with CAN it does "
                        "nothing, since no guest is needed")
    g.add_argument("--kernel-package", metavar="PKG",
                   help="with --prepare: Debian kernel package (default: what linux-image-amd64 "
                        "depends on now, e.g. linux-image-6.1.0-58-amd64)")
    g.add_argument("--memory", default="3G", metavar="SIZE",
                   help="guest memory, e.g. 3G or 2048M (default: %(default)s; numpy, MuJoCo "
                        "and pytest run in it, from the host's files)")
    g.add_argument("--cpus", type=int, default=None, metavar="N",
                   help="guest CPUs (default: 2, with --split 1: the guest then runs only the firmware, "
                        "and the host's cores are left to the simulated hand and the planner; TCG runs one "
                        "host thread per CPU)")
    g.add_argument("--cpu-model", default=qemu.DEFAULT_CPU_MODEL, metavar="MODEL",
                   help="QEMU -cpu of the guest (default: %(default)s; `qemu-system-x86_64 -cpu help` lists them)")
    g.add_argument("--boot-timeout", type=float, default=300.0, metavar="S",
                   help="give up when the command has not started after S seconds (default: "
                        "%(default)s; a TCG boot takes 5-60 s depending on the machine's load)")
    g.add_argument("--timeout", type=float, metavar="S",
                   help="stop the guest when the command runs longer than S seconds (default: "
                        "no limit)")
    g.add_argument("--keep", action="store_true",
                   help="keep the run folder (console log, initrd, serial captures) and print it")
    p.add_argument("--json", action="store_true", help="with --prepare: print the image as JSON")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="say what the rig does on stderr (mode, boot time, total time)")
    return p


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command and args.command[0] == "--":
        args.command = args.command[1:]
    try:
        args.memory_mib = qemu.parse_memory_mib(args.memory)
        args.extra_env = job.parse_env_assignments(args.env)
    except ValueError as exc:
        parser.error(str(exc))
    if args.cpus is None:
        args.cpus = 1 if args.split else 2
    if args.cpus < 1:
        parser.error("--cpus must be at least 1")
    if args.prepare and args.command:
        parser.error("--prepare takes no command")
    if not args.prepare and not args.command:
        parser.error("no command given (usage: allegro-rig [options] -- COMMAND...)")
    if args.netns and args.mode == "qemu":
        parser.error("--netns runs natively; it cannot be combined with --mode qemu")
    if args.netns and args.split:
        parser.error("--netns has no guest to split; use one or the other")
    if args.peer_line and not args.split:
        parser.error("--peer-line is a line of the split rig: give --split too")
    if args.kernel_package and not args.prepare:
        parser.error("--kernel-package goes with --prepare")
    return args


def choose_mode(requested: str, netns: bool, has_can: bool) -> str:
    """'netns', 'native' or 'qemu'; ValueError when native is asked for without CAN."""
    if netns:
        return "netns"
    if requested == "native" and not has_can:
        raise ValueError("--mode native: this kernel has no CAN (socket(AF_CAN) fails); "
                         "use --mode auto or qemu")
    if requested == "auto":
        return "native" if has_can else "qemu"
    return requested


def _say(msg: str) -> None:
    print(f"{PROG}: {msg}", file=sys.stderr, flush=True)


def run_native(command: Sequence[str], can_interface: str | None, mode: str,
               extra_env: dict[str, str]) -> int:
    env = dict(os.environ)
    env["ALLEGRO_RIG"] = mode
    env.pop("ALLEGRO_RIG_CAN", None)
    if can_interface:
        env["ALLEGRO_RIG_CAN"] = can_interface
        native.load_vcan()
    env.update(extra_env)
    argv = native.netns_argv(command, can_interface, as_root=os.geteuid() == 0)
    try:
        proc = subprocess.Popen(argv, env=env)
    except FileNotFoundError:
        raise guest.RigError("unshare not found: install util-linux") from None
    return _wait_forwarding_signals(proc)


def _wait_forwarding_signals(proc: subprocess.Popen) -> int:
    """The child's exit status (128+N for signal N). The child shares our terminal's process
    group, so Ctrl-C reaches it directly; we wait for it to finish and pass SIGTERM/SIGHUP on."""
    def forward(signum, _frame):
        proc.send_signal(signum)
    old = {s: signal.signal(s, forward) for s in (signal.SIGTERM, signal.SIGHUP)}
    old[signal.SIGINT] = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        rc = proc.wait()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    return 128 - rc if rc < 0 else rc


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    log = _say if args.verbose else (lambda _m: None)
    try:
        mode = choose_mode(args.mode, args.netns,
                           has_can=False if args.netns else native.kernel_has_can())
    except ValueError as exc:
        _say(str(exc))
        return EXIT_RIG_FAILED
    root = image.cache_root(os.environ)
    try:
        if args.prepare:
            return _prepare(args, mode, root)
        if os.environ.get(split.INSIDE_ENV) != "1":   # once, not again by the split rig's re-run
            log(f"mode {mode}" + (" (split)" if args.split and mode == "qemu" else ""))
        if mode in ("native", "netns"):
            return run_native(args.command, None if mode == "netns" else args.can_interface,
                              mode, args.extra_env)
        if args.split:
            return _run_split(args, root, log)
        img = image.image_for_run(root, log=_say)
        cwd = os.getcwd()
        workdir = (args.workdir or job.find_workdir(Path(cwd))).resolve()
        if workdir == Path("/"):
            raise guest.RigError("refusing to export / read-write into the guest (the current "
                                 "directory is not inside a checkout); pass --workdir DIR")
        env = job.guest_environment(os.environ, "qemu", args.can_interface,
                                    sys.stdout.isatty(), args.extra_env)
        opts = guest.GuestOptions(memory_mib=args.memory_mib, cpus=args.cpus, cpu_model=args.cpu_model,
                                  boot_timeout_s=args.boot_timeout, timeout_s=args.timeout,
                                  keep_run_dir=args.keep)
        times = guest.RunTimes()
        rc = guest.run(img, args.command, cwd, env, workdir, opts,
                       sys.stdout.buffer, sys.stderr.buffer, log=log, times=times)
        return rc
    except (kernel.KernelError, guest.RigError) as exc:
        _say(str(exc))
        for line in getattr(exc, "details", []):
            print(f"  | {line}", file=sys.stderr)
        run_dir = getattr(exc, "run_dir", None)
        if run_dir:
            _say(f"console log and serial captures kept in {run_dir}")
        return EXIT_RIG_FAILED
    except guest.Interrupted as exc:
        _say(f"stopped the guest ({exc})")
        return 128 + exc.signum


def _run_split(args: argparse.Namespace, root: Path, log) -> int:
    """The split rig (split.py): first re-run allegro-rig inside a fresh network namespace, then
    boot the guest there and run the command on the host."""
    if os.environ.get(split.INSIDE_ENV) != "1":
        env = dict(os.environ, **{split.INSIDE_ENV: "1"})
        try:
            proc = subprocess.Popen(split.reexec_argv(sys.argv[1:], as_root=os.geteuid() == 0), env=env)
        except FileNotFoundError:
            raise guest.RigError("unshare not found: install util-linux") from None
        return _wait_forwarding_signals(proc)
    img = image.image_for_run(root, log=_say)
    agent_binary = agent.prepare(root, log=_say)
    workdir = (args.workdir or job.find_workdir(Path(os.getcwd()))).resolve()
    env = dict(os.environ)
    env.update(args.extra_env)
    opts = guest.GuestOptions(memory_mib=args.memory_mib, cpus=args.cpus, cpu_model=args.cpu_model,
                              boot_timeout_s=args.boot_timeout, timeout_s=args.timeout, keep_run_dir=args.keep)
    return split.run(img, agent_binary, args.command, env, workdir, opts, args.can_interface,
                     log=log, stderr=sys.stderr.buffer, peer_line=args.peer_line)


def _prepare(args: argparse.Namespace, mode: str, root: Path) -> int:
    if mode == "native" and args.mode == "auto":
        msg = "this kernel has CAN: the native rig needs no guest kernel (nothing to prepare)"
        print(json.dumps({"mode": "native"}) if args.json else f"{PROG}: {msg}")
        return 0
    img = image.prepare(root, args.kernel_package, log=_say)
    agent.prepare(root, log=_say)   # the split rig's guest agent (small; nothing installed)
    if args.json:
        print(json.dumps({"mode": "qemu", "version": img.version, "package": img.package,
                          "kernel": str(img.kernel), "initrd": str(img.base_initrd),
                          "modules": list(img.modules)}))
    else:
        print(f"{PROG}: guest {img.version} ready in {img.kernel.parent}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
