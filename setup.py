"""The one compiled extension of batbot, the Ruckig re-plan's per-tick glue (core/planning/ruckig_glue.cpp); the rest
of the project's metadata is in pyproject.toml. Built against the ruckig wheel's headers and with the nanobind whose
internals ABI is the one the ruckig wheel's binding was built with (both pinned in pyproject.toml's build
requirements), so that it shares the binding's types."""

import importlib.util
from pathlib import Path

import nanobind
from setuptools import Extension, setup


def ruckig_include() -> Path:
    """The ruckig wheel's C++ headers (installed beside its binding, in site-packages/include)."""
    spec = importlib.util.find_spec("ruckig")
    if spec is None or spec.origin is None:
        raise RuntimeError("building batbot needs the ruckig wheel (a build requirement in pyproject.toml)")
    include = Path(spec.origin).parent / "include"
    if not (include / "ruckig" / "trajectory.hpp").is_file():
        raise RuntimeError(f"the ruckig wheel has no C++ headers under {include}")
    return include


NANOBIND = Path(nanobind.__file__).parent

setup(ext_modules=[Extension(
    "batbot.core.planning._ruckig_glue",
    sources=["core/planning/ruckig_glue.cpp", str(NANOBIND / "src" / "nb_combined.cpp")],
    include_dirs=[nanobind.include_dir(), str(NANOBIND / "ext" / "robin_map" / "include"), str(ruckig_include())],
    # as the ruckig binding is built (its CMake config's definitions; -O3 release), nanobind's recommended flags
    extra_compile_args=["-std=c++20", "-O3", "-DNDEBUG", "-DWITH_CLOUD_CLIENT", "-fvisibility=hidden",
                        "-fno-strict-aliasing"],
    language="c++",
)])
