"""The console scripts of the components that need an extra of the distribution (pyproject.toml
[project.optional-dependencies]). Each checks that the extra's modules are installed before it
imports its component, so `allegro-sim` after a plain `pip install .` says what to install
instead of ending in an ImportError from deep inside the simulator."""
from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable

# extra -> the modules it brings (import names)
EXTRAS = {
    "sim": ("mujoco", "can", "serial", "dask", "distributed"),
    "log": ("mcap", "foxglove", "mcap_protobuf", "zstandard", "lz4", "can"),
    "rig": ("can", "serial"),
}


def missing(extras: tuple[str, ...]) -> list[str]:
    """The modules of `extras` that cannot be imported here, in order, each once."""
    names = dict.fromkeys(m for e in extras for m in EXTRAS[e])
    return [m for m in names if importlib.util.find_spec(m) is None]


def launcher(program: str, extras: tuple[str, ...], target: str) -> Callable[[], int]:
    """A console script: exit 2 naming the missing modules and the extras, else `target`
    ("module:function") imported and run. The import is here, not at the top, because it is the
    one the check guards."""
    def main() -> int:
        lacking = missing(extras)
        if lacking:
            print(f"{program}: needs the Python modules {', '.join(lacking)}, which are not installed: "
                  f"pip install 'allegro-cdscms[{','.join(extras)}]'", file=sys.stderr)
            return 2
        module, function = target.split(":")
        return getattr(importlib.import_module(module), function)()
    return main


sim = launcher("allegro-sim", ("sim",), "allegro_tools.sim.cli:main")
ablation = launcher("allegro-ablation", ("sim",), "allegro_tools.sim.ablation:main")
log = launcher("allegro-log", ("log",), "allegro_tools.log.cli:main")
demo = launcher("allegro-demo", ("sim", "log", "rig"), "allegro_tools.ops.demo:main")
