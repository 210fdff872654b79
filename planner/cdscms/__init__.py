"""CDS/CMS grasp-stiffness planner: grasp model, optimisation, experiments."""
import os as _os

# The planner multiplies matrices of at most a few dozen rows; BLAS worker threads only add
# synchronisation (L-BFGS-B ran 4x slower with them on a loaded 2-core machine). Takes effect
# when cdscms is imported before numpy; an explicit setting by the user wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
