"""Module load order from `depends=` strings, as measured on Debian's 6.1.0-N-amd64."""

from __future__ import annotations

import lzma

import pytest

from allegro_tools.rig import modules

# `strings X.ko | grep depends=` of linux-image-6.1.0-58-amd64 (canonical names)
MEASURED = {
    "virtio_ring": (), "virtio": ("virtio_ring",), "virtio_pci_legacy_dev": (),
    "virtio_pci_modern_dev": (),
    "virtio_pci": ("virtio_ring", "virtio_pci_modern_dev", "virtio_pci_legacy_dev", "virtio"),
    "netfs": (), "fscache": ("netfs",), "9pnet": (), "9pnet_virtio": ("virtio", "9pnet", "virtio_ring"),
    "9p": ("9pnet", "fscache", "netfs"), "can": (), "can_raw": ("can",), "can_dev": (),
    "vcan": ("can_dev",), "veth": (), "failover": (), "net_failover": ("failover",),
    "virtio_net": ("virtio_ring", "virtio", "net_failover"), "virtio_console": ("virtio", "virtio_ring"),
    "slcan": ("can_dev",), "can_gw": ("can",),
}


def test_load_order_puts_dependencies_first_and_covers_the_reference():
    order = modules.load_order(modules.ROOT_MODULES, MEASURED.__getitem__)
    modules.check_order(order, MEASURED.__getitem__)
    assert sorted(order) == sorted(modules.REFERENCE_ORDER)
    assert len(order) == len(set(order))


def test_the_measured_reference_order_is_valid():
    modules.check_order(modules.REFERENCE_ORDER, MEASURED.__getitem__)


def test_check_order_names_the_violation():
    with pytest.raises(ValueError, match="'vcan' is loaded before its dependency 'can_dev'"):
        modules.check_order(["vcan", "can_dev"], MEASURED.__getitem__)


def test_builtin_modules_are_skipped():
    order = modules.load_order(["9p"], MEASURED.__getitem__, builtin={"netfs", "fscache"})
    assert order == ["9pnet", "9p"]


def test_missing_module_names_who_needs_it():
    deps = dict(MEASURED)
    del deps["can_dev"]
    with pytest.raises(ValueError, match="'can_dev' not found \\(needed by vcan\\)"):
        modules.load_order(["vcan"], deps.__getitem__)


def test_cycle_is_reported():
    deps = {"a": ("b",), "b": ("a",)}
    with pytest.raises(ValueError, match="cycle: a -> b -> a"):
        modules.load_order(["a"], deps.__getitem__)


def test_dash_and_underscore_are_one_name():
    assert modules.canonical_name("can-raw") == "can_raw"
    assert modules.load_order(["can-raw"], MEASURED.__getitem__) == ["can", "can_raw"]


def _modinfo(depends: str) -> bytes:
    return b"\x7fELF....\0license=GPL\0depends=" + depends.encode() + b"\0retpoline=Y\0name=x\0"


@pytest.mark.parametrize("text,deps", [("", ()), ("can", ("can",)), ("can-dev,virtio", ("can_dev", "virtio"))])
def test_parse_depends(text, deps):
    assert modules.parse_depends(_modinfo(text)) == deps


def test_parse_depends_rejects_non_modules():
    with pytest.raises(ValueError, match="not a kernel module"):
        modules.parse_depends(b"\x7fELF no modinfo here")


def test_index_and_read_handle_xz_and_builtin(tmp_path):
    tree = tmp_path / "lib" / "modules" / "6.1.0-1-amd64"
    (tree / "kernel" / "net" / "can").mkdir(parents=True)
    (tree / "kernel" / "net" / "can" / "can-raw.ko.xz").write_bytes(lzma.compress(_modinfo("can")))
    (tree / "kernel" / "net" / "can" / "can.ko").write_bytes(_modinfo(""))
    (tree / "modules.builtin").write_text("kernel/fs/netfs/netfs.ko\nkernel/net/9p/9pnet.ko\n")
    index = modules.index_module_tree(tree)
    assert set(index) == {"can", "can_raw"}
    assert modules.parse_depends(modules.read_module(index["can_raw"])) == ("can",)
    assert modules.read_builtin(tree) == {"netfs", "9pnet"}
    assert modules.read_builtin(tmp_path) == set()
