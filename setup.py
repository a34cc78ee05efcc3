"""batbot's two compiled extensions, the per-tick glue in C++; the rest of the project's metadata is in pyproject.toml.

- `_ruckig_glue` (core/planning/ruckig_glue.cpp), the Ruckig re-plan's glue: built against the ruckig wheel's headers
  and with the nanobind whose internals ABI is the one the ruckig wheel's binding was built with (both pinned in
  pyproject.toml's build requirements), so that it shares the binding's types; its Ruckig calculate uses the binding's
  own compiled step solvers (core/planning/ruckig_solvers.cpp: found by name in the loaded binding).
- `_dynamics_glue` (core/planning/dynamics_glue.cpp), the dynamics check's RNEA: Pinocchio's, header-only, from the
  libpinocchio wheel's headers (and Eigen's from cmeel-eigen), the versions pinned beside the runtime pin.
"""

import importlib.util
from importlib.metadata import distribution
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


def ruckig_version() -> str:
    """The version of the ruckig wheel built against (its headers)."""
    return distribution("ruckig").version


def cmeel_include(wheel: str, sub: str, header: str) -> Path:
    """The C++ headers a cmeel wheel (a build requirement in pyproject.toml) installs under cmeel.prefix/include."""
    include = Path(distribution(wheel).locate_file(Path("cmeel.prefix") / "include" / sub))
    if not (include / header).is_file():
        raise RuntimeError(f"the {wheel} wheel has no {header} under {include}")
    return include


NANOBIND = Path(nanobind.__file__).parent
NANOBIND_INCLUDES = [nanobind.include_dir(), str(NANOBIND / "ext" / "robin_map" / "include")]
# nanobind's recommended flags, -O3 release; no debug information (Python's own flags ask for it: 70 MB for the
# dynamics glue's templates, and a slower build)
FLAGS = ["-std=c++20", "-O3", "-DNDEBUG", "-fvisibility=hidden", "-fno-strict-aliasing", "-g0"]

ruckig_glue = Extension(
    "batbot.core.planning._ruckig_glue",
    # (ruckig_solvers.cpp: Ruckig's compiled step solvers, the binding's own, for the glue's calculate)
    sources=["core/planning/ruckig_glue.cpp", "core/planning/ruckig_solvers.cpp",
             str(NANOBIND / "src" / "nb_combined.cpp")],
    include_dirs=[*NANOBIND_INCLUDES, str(ruckig_include())],
    # WITH_CLOUD_CLIENT as the ruckig binding is built (its CMake config); the version built against, which the glue
    # checks at import (its calculate calls the binding's step solvers on objects laid out by these headers)
    extra_compile_args=[*FLAGS, "-DWITH_CLOUD_CLIENT", f'-DBATBOT_RUCKIG_VERSION="{ruckig_version()}"'],
    libraries=["dl"],  # dlopen/dlsym (in libc itself from glibc 2.34 on)
    language="c++",
)

dynamics_glue = Extension(
    "batbot.core.planning._dynamics_glue",
    # (nanobind's runtime through a source of its own: the Ruckig glue compiles nb_combined.cpp itself)
    sources=["core/planning/dynamics_glue.cpp", "core/planning/dynamics_glue_nanobind.cpp"],
    # Pinocchio's headers, and Boost's, which libpinocchio's dependency cmeel-boost installs beside them
    include_dirs=[*NANOBIND_INCLUDES, str(NANOBIND / "src"),
                  str(cmeel_include("libpinocchio", "", "pinocchio/algorithm/rnea.hpp")),
                  str(cmeel_include("cmeel-eigen", "eigen3", "Eigen/Core"))],
    # the definitions pinocchio's CMake config gives its users (its boost variant of joints needs the larger limits);
    # without PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION, so header-only: nothing of libpinocchio is linked. No fused
    # multiply-adds (the J2/J3 share rounds each product, as the numba kernel it replaced did)
    extra_compile_args=[*FLAGS, "-ffp-contract=off", "-DBOOST_MPL_LIMIT_LIST_SIZE=30",
                        "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30", "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
                        "-DBOOST_FUSION_INVOKE_MAX_ARITY=12"],
    language="c++",
)

# the two build side by side (the dynamics glue's Pinocchio headers take about a minute)
setup(ext_modules=[ruckig_glue, dynamics_glue], options={"build_ext": {"parallel": 2}})
