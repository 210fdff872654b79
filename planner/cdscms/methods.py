"""The closed-loop methods `cdscms execute --method` and allegro-ablation compare: the method itself
and the paper's ablation (section V), as changes to OptimiseConfig (optimise.py's module docstring
has the two readings of the ablation). Names only, no numpy: the CLIs' --help reads them."""
from __future__ import annotations

METHODS = ("full", "ablation", "ablation-offset")
DEFAULT_METHODS = ("full", "ablation")
# OptimiseConfig changes per method (optimise.py, module docstring: the two ablation readings)
METHOD_CONFIG = {
    "full": {},
    "ablation": {"stabilise_each_step": False, "pcr_term": False, "ablation_reference": "optimised"},
    "ablation-offset": {"stabilise_each_step": False, "pcr_term": False, "ablation_reference": "initial-offset"},
}
METHOD_HELP = ("ablation commands the optimised poses as they are (the initial squeeze is given up), "
               "ablation-offset carries the initial squeeze offset along")
