"""The QEMU command line of the rig guest (TCG, host root over 9p, four serial lines).

TCG, not KVM: on the development and CI machines a KVM guest hangs right after the kernel is
decompressed (seen with Debian 12's 6.1 kernel). `-nodefaults` keeps the emulated machine small
(no VGA, no NIC: the guest only needs loopback and vcan0).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from .initramfs import HOST_ROOT_TAG, WORK_TAG


def parse_memory_mib(text: str) -> int:
    """'3G', '3072M', '3072' (MiB) -> MiB; ValueError for anything else or below 256 MiB."""
    m = re.fullmatch(r"\s*(\d+)\s*([GgMm]?)i?[Bb]?\s*", text)
    if not m:
        raise ValueError(f"guest memory must look like 3G or 3072M, got {text!r}")
    mib = int(m.group(1)) * (1024 if m.group(2).lower() == "g" else 1)
    if mib < 256:
        raise ValueError(f"guest memory {text!r} is below 256 MiB; the guest would not boot")
    return mib


DEFAULT_CPU_MODEL = "max"


@dataclass(frozen=True)
class GuestSpec:
    """Everything QEMU needs for one run. Paths are host paths."""

    kernel: Path
    initrd: Path
    workdir: Path | None          # exported read-write at the same path in the guest
    console_log: Path             # ttyS0: kernel messages and /init diagnostics
    stdout_file: Path             # ttyS1: the command's stdout
    stderr_file: Path             # ttyS2: the command's stderr
    control_file: Path            # ttyS3: /init's progress and the exit status
    memory_mib: int = 3072
    cpus: int = 2
    cpu_model: str = DEFAULT_CPU_MODEL    # QEMU -cpu
    security_model: str = "passthrough"   # needs root on the host; "none" otherwise
    qemu: str = "qemu-system-x86_64"
    split: SplitLinks | None = None       # the split rig's NIC, CAN lines and agent (split.py)


@dataclass(frozen=True)
class SplitLinks:
    """What joins the split rig's guest to the host: a NIC on the host's tap device (LCM),
    virtio consoles (hvc0, hvc1, ... in this order) served as TCP sockets on the host's loopback
    (the CAN lines), and the guest agent's virtio serial port as a unix socket."""

    tap: str
    mac: str
    can_ports: tuple[int, ...]
    agent_socket: Path
    agent_port_name: str = "org.qemu.guest_agent.0"


def kernel_cmdline() -> str:
    # quiet: only errors on the console; panic=-1 + -no-reboot: a panic ends QEMU at once.
    return "console=ttyS0 quiet panic=-1 rdinit=/init"


def qemu_argv(spec: GuestSpec) -> list[str]:
    """argv for subprocess; the serial order matches initramfs.py (console, out, err, control)."""
    if spec.cpus < 1:
        raise ValueError(f"cpus must be >= 1, got {spec.cpus}")
    if spec.security_model not in ("passthrough", "none", "mapped-xattr", "mapped-file"):
        raise ValueError(f"unknown 9p security model {spec.security_model!r}")
    argv = [spec.qemu, "-accel", "tcg,thread=multi", "-cpu", spec.cpu_model, "-smp", str(spec.cpus),
            "-m", str(spec.memory_mib), "-nodefaults", "-display", "none", "-monitor", "none",
            "-no-reboot", *(_split_devices(spec.split) if spec.split else ["-net", "none"]),
            "-kernel", str(spec.kernel), "-initrd", str(spec.initrd), "-append", kernel_cmdline(),
            "-virtfs", _virtfs(Path("/"), HOST_ROOT_TAG, spec.security_model, readonly=True)]
    if spec.workdir is not None:
        argv += ["-virtfs", _virtfs(spec.workdir, WORK_TAG, spec.security_model, readonly=False)]
    for i, path in enumerate((spec.console_log, spec.stdout_file, spec.stderr_file, spec.control_file)):
        argv += ["-chardev", f"file,id=s{i},path={_escape(str(path))}", "-serial", f"chardev:s{i}"]
    return argv


def _split_devices(links: SplitLinks) -> list[str]:
    argv = ["-netdev", f"tap,id=n0,ifname={_escape(links.tap)},script=no,downscript=no",
            "-device", f"virtio-net-pci,netdev=n0,mac={links.mac}",
            "-device", "virtio-serial-pci,max_ports=8"]
    for i, port in enumerate(links.can_ports):
        # nodelay: a frame is one short write; Nagle would hold it for the peer's delayed ACK
        argv += ["-chardev", f"socket,id=can{i},host=127.0.0.1,port={port},server=on,wait=off,nodelay=on",
                 "-device", f"virtconsole,chardev=can{i}"]
    argv += ["-chardev", f"socket,id=agent,path={_escape(str(links.agent_socket))},server=on,wait=off",
             "-device", f"virtserialport,chardev=agent,name={links.agent_port_name}"]
    return argv


def _escape(value: str) -> str:
    # QEMU option values: a comma is written as two commas.
    return value.replace(",", ",,")


def _virtfs(path: Path, tag: str, security_model: str, readonly: bool) -> str:
    opts = [f"local,path={_escape(str(path))}", f"mount_tag={tag}", f"security_model={security_model}"]
    if readonly:
        opts.append("readonly=on")
    opts.append("multidevs=remap")  # the host root spans several file systems (inode clashes)
    return ",".join(opts)
