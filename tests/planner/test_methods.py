"""methods.py: every method is a valid change of OptimiseConfig, and the ablation switches off what
the paper's ablation removes."""
import dataclasses

from cdscms.methods import DEFAULT_METHODS, METHOD_CONFIG, METHODS
from cdscms.optimise import OptimiseConfig


def test_every_method_is_a_valid_optimise_config():
    assert set(METHOD_CONFIG) == set(METHODS) and set(DEFAULT_METHODS) <= set(METHODS)
    fields = {f.name for f in dataclasses.fields(OptimiseConfig)}
    for method, change in METHOD_CONFIG.items():
        assert set(change) <= fields, method
        dataclasses.replace(OptimiseConfig(), **change)    # OptimiseConfig's own checks accept it


def test_the_ablation_removes_the_stabilisation_and_the_pcr_term():
    full = dataclasses.replace(OptimiseConfig(), **METHOD_CONFIG["full"])
    assert full.stabilise_each_step and full.pcr_term
    for method in ("ablation", "ablation-offset"):
        cfg = dataclasses.replace(OptimiseConfig(), **METHOD_CONFIG[method])
        assert not cfg.stabilise_each_step and not cfg.pcr_term
