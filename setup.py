"""The one build step pyproject.toml cannot state: allegro_core_py, the Python bindings of
allegro-fw's control core (firmware/python/allegro_core_py.cc), compiled from the firmware's own
sources (firmware/src/core, firmware/src/config) for `pip install .` and wheels.

It needs what the firmware's build needs (tools/setup/debian-packages.txt: a C++20 compiler,
libeigen3-dev, libtomlplusplus-dev, pybind11-dev) and the lcm wheel (build requirement: lcm-gen for
the C++ LCM headers, lcm_coretypes.h). ALLEGRO_CORE_PY=skip leaves it out: the editable install of
`make setup`, where `make build` compiles the same module incrementally with the firmware
(firmware/cmake/python.cmake) and the Makefile puts build/firmware/python on the path; and the
robot PC's wheel (tools/allegro_tools/deploy/install.sh), which runs the firmware, not native simulations.
"""
from __future__ import annotations

import importlib.util
import os
import shlex
import subprocess
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent
FW = ROOT / "firmware"
MODE_ENV = "ALLEGRO_CORE_PY"   # "skip": a wheel without the module (make setup's editable install, make install)


def pkg_config(package: str, debian: str) -> list[str]:
    try:
        out = subprocess.run(["pkg-config", "--cflags", "--libs", package], check=True, capture_output=True, text=True)
    except (OSError, subprocess.CalledProcessError) as e:
        raise SystemExit(f"allegro_core_py needs {package} (Debian: apt-get install {debian}; "
                         f"tools/setup/debian-packages.txt): pkg-config: {e}") from e
    return shlex.split(out.stdout)


class BuildCore(build_ext):
    """Generates the C++ LCM headers (the bindings take lcmt_allegro_control.COMMAND_*) before compiling."""

    def build_extensions(self) -> None:
        spec = importlib.util.find_spec("lcm")
        if spec is None or spec.origin is None:
            raise SystemExit("allegro_core_py needs the lcm wheel at build time (pyproject.toml [build-system])")
        site = Path(spec.origin).resolve().parents[1]          # the wheel's bin/ and include/ are beside lcm/
        gen = Path(self.build_temp).resolve() / "lcm_gen"
        gen.mkdir(parents=True, exist_ok=True)
        subprocess.run([str(site / "bin" / "lcm-gen"), "--cpp", "--cpp-std", "c++11", "--cpp-hpath", str(gen),
                        *map(str, sorted((ROOT / "protocol" / "lcm").glob("*.lcm")))], check=True)
        flags = pkg_config("eigen3", "libeigen3-dev") + pkg_config("tomlplusplus", "libtomlplusplus-dev")
        for ext in self.extensions:
            ext.include_dirs += [str(gen), str(site / "include")]
            # -g0: Python's own CFLAGS ask for -g, which only makes the module big and the build slow
            ext.extra_compile_args += ["-std=c++20", "-O2", "-g0", "-fvisibility=hidden"] + [f for f in flags if not f.startswith("-l")]
            ext.extra_link_args += [f for f in flags if f.startswith("-l")]
        super().build_extensions()


def extensions() -> list[Extension]:
    if os.environ.get(MODE_ENV) == "skip":
        return []
    sources = ["firmware/python/allegro_core_py.cc"] + [str(p.relative_to(ROOT)) for d in ("core", "config")
                                                        for p in sorted((FW / "src" / d).glob("*.cc"))]
    return [Extension("allegro_core_py", sources, language="c++",
                      include_dirs=[str(FW / "src" / d) for d in ("core", "config", "shell")])]


setup(ext_modules=extensions(), cmdclass={"build_ext": BuildCore})
