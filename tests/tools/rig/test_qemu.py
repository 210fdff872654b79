"""QEMU argv and guest memory parsing."""

from __future__ import annotations

from pathlib import Path

import pytest

from allegro_tools.rig import qemu


@pytest.mark.parametrize("text,mib", [("3G", 3072), ("3072M", 3072), ("2048", 2048), ("1g", 1024),
                                      (" 512MiB ", 512), ("4GB", 4096), ("256", 256)])
def test_parse_memory_mib(text, mib):
    assert qemu.parse_memory_mib(text) == mib


@pytest.mark.parametrize("text", ["", "G", "3T", "-1G", "1.5G", "3 G B", "abc"])
def test_parse_memory_rejects_garbage(text):
    with pytest.raises(ValueError, match="look like"):
        qemu.parse_memory_mib(text)


def test_parse_memory_rejects_too_little():
    with pytest.raises(ValueError, match="below 256 MiB"):
        qemu.parse_memory_mib("255M")


def _spec(**kw) -> qemu.GuestSpec:
    base = dict(kernel=Path("/c/vmlinuz"), initrd=Path("/r/initrd"), workdir=Path("/work/a,b"),
                console_log=Path("/r/console.log"), stdout_file=Path("/r/stdout"),
                stderr_file=Path("/r/stderr"), control_file=Path("/r/control"))
    base.update(kw)
    return qemu.GuestSpec(**base)


def _after(argv: list[str], flag: str) -> list[str]:
    return [argv[i + 1] for i, a in enumerate(argv) if a == flag]


def test_argv_uses_tcg_and_the_two_exports():
    argv = qemu.qemu_argv(_spec())
    assert argv[0] == "qemu-system-x86_64"
    assert _after(argv, "-accel") == ["tcg,thread=multi"]   # KVM hangs on these machines
    assert "-enable-kvm" not in argv
    assert _after(argv, "-smp") == ["2"] and _after(argv, "-m") == ["3072"]
    assert _after(argv, "-kernel") == ["/c/vmlinuz"] and _after(argv, "-initrd") == ["/r/initrd"]
    root, work = _after(argv, "-virtfs")
    assert root == ("local,path=/,mount_tag=hostroot,security_model=passthrough,readonly=on,"
                    "multidevs=remap")
    assert work == "local,path=/work/a,,b,mount_tag=work,security_model=passthrough,multidevs=remap"
    assert "-no-reboot" in argv and _after(argv, "-net") == ["none"]
    assert "panic=-1" in _after(argv, "-append")[0] and "console=ttyS0" in _after(argv, "-append")[0]


def test_cpu_model_is_passed_through():
    assert _after(qemu.qemu_argv(_spec()), "-cpu") == ["max"]
    assert _after(qemu.qemu_argv(_spec(cpu_model="Haswell-noTSX-IBRS")), "-cpu") == ["Haswell-noTSX-IBRS"]


def test_serial_lines_in_the_order_init_uses():
    argv = qemu.qemu_argv(_spec())
    assert _after(argv, "-serial") == ["chardev:s0", "chardev:s1", "chardev:s2", "chardev:s3"]
    assert _after(argv, "-chardev") == ["file,id=s0,path=/r/console.log", "file,id=s1,path=/r/stdout",
                                        "file,id=s2,path=/r/stderr", "file,id=s3,path=/r/control"]


def test_no_workdir_means_one_export_and_options_are_checked():
    assert len(_after(qemu.qemu_argv(_spec(workdir=None)), "-virtfs")) == 1
    unprivileged = _after(qemu.qemu_argv(_spec(security_model="none")), "-virtfs")
    assert all("security_model=none" in v for v in unprivileged)
    with pytest.raises(ValueError, match="cpus"):
        qemu.qemu_argv(_spec(cpus=0))
    with pytest.raises(ValueError, match="security model"):
        qemu.qemu_argv(_spec(security_model="bogus"))
