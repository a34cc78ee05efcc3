"""The layering: loading a config is config only (the sections live in config-only modules beside their owners, so
reading and validating an experiment config loads neither Pinocchio, PyBullet nor numba; a fresh interpreter, this
one's environment), and no lower package imports a higher one."""

import ast
import json
import subprocess
import sys
from pathlib import Path

HEAVY = ("pinocchio", "pybullet", "numba")


def test_loading_a_config_imports_no_physics_or_compiler_library():
    code = ("import json, sys; from batbot.core.config import load_config; c = load_config(); "
            "c.with_fields({'planner.variant': 'ruckig', 'estimator.kind': 'kalman'}); "
            f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_the_config_sections_are_the_owners_classes():
    """One class per section: the owners' modules use the config-only module's class, not a copy."""
    from batbot.core.config import ExperimentConfig
    from batbot.core.sensing import estimation
    from batbot.core.world import ball, simulation

    fields = ExperimentConfig.model_fields
    assert fields["ball"].annotation is ball.BallConfig
    assert fields["sim"].annotation is simulation.SimConfig
    assert fields["estimator"].annotation is estimation.EstimatorConfig


# ---- the import direction: no lower package imports a higher one --------------------------------------------------

CORE = Path(__file__).resolve().parents[1] / "core"
RANK = {"world": 0, "sensing": 1, "throws": 1, "planning": 1, "experiments": 2, "reporting": 3}
FOUNDATIONS = ("atomic", "compile_cache", "errors", "paths", "plotting", "provenance", "validation")


def _imported(path: Path) -> set[tuple[str, ...]]:
    """The batbot.core modules a file imports (as paths of names under core/), by its syntax tree."""
    here = path.relative_to(CORE).parts[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - (node.level - 1)]
                out.add((*base, *(node.module or "").split(".")) if node.module else tuple(base))
            elif (node.module or "").startswith("batbot.core."):
                out.add(tuple(node.module.split(".")[2:]))
        elif isinstance(node, ast.Import):
            out |= {tuple(a.name.split(".")[2:]) for a in node.names if a.name.startswith("batbot.core.")}
    return {tuple(p for p in m if p) for m in out}


def test_no_lower_package_imports_a_higher_one():
    """world < sensing, throws, planning (side by side, apart) < experiments (with the section-4 analyses, which run
    planners) < reporting."""
    wrong = []
    for path in sorted(CORE.rglob("*.py")):
        parts = path.relative_to(CORE).parts
        if len(parts) < 2 or parts[0] not in RANK:
            continue
        for target in _imported(path):
            if target and target[0] in RANK and target[0] != parts[0] and RANK[target[0]] >= RANK[parts[0]]:
                wrong.append(f"{'/'.join(parts)} imports {'.'.join(target)}")
    assert wrong == []


def test_the_foundations_import_no_stage_and_the_config_only_config_modules():
    """The top-level helpers import no stage package; core/config.py imports only the sections' config modules."""
    for name in FOUNDATIONS:
        assert not [t for t in _imported(CORE / f"{name}.py") if t and t[0] in RANK], name
    sections = [t for t in _imported(CORE / "config.py") if t and t[0] in RANK]
    assert sections and all(t[-1].endswith("config") for t in sections), sections
