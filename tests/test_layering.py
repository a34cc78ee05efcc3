"""Loading a config is config only: the sections live in config-only modules beside their owners, so reading and
validating an experiment config loads neither Pinocchio, PyBullet nor numba (a fresh interpreter, this one's
environment)."""

import json
import subprocess
import sys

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
