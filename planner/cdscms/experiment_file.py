"""What the rig needs from a planner experiment file (planner/experiments/NAME.toml): the
simulated object, the hand's orientation, the initial posture and the paper's printed row.

The planner's own loader (experiment.py) reads the files through read_experiment_file. This
module imports nothing but the standard library: numpy and scipy take minutes to import in the
emulated guest, and allegro-demo, allegro-ablation and allegro-sim's grasp cache need only these
fields.
"""
from __future__ import annotations

import math
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path


def _experiments_dir() -> Path:
    """planner/experiments of the checkout; installed on the robot PC (tools/allegro_tools/deploy/install.sh: the
    venv is PREFIX/lib/allegro-cdscms/venv) PREFIX/share/allegro-cdscms/experiments, where operators
    find them; installed by pip, share/allegro-cdscms/experiments of the environment (pyproject.toml
    data-files)."""
    checkout = Path(__file__).resolve().parents[2] / "planner" / "experiments"
    venv = Path(sys.prefix).resolve()
    share = Path("share") / "allegro-cdscms" / "experiments"
    candidates = [checkout] + ([venv.parents[2] / share] if len(venv.parents) > 2 else []) + [venv / share]
    return next((d for d in candidates if d.is_dir()), checkout)


EXPERIMENTS_DIR = _experiments_dir()
ALL_EXPERIMENTS = ("apple1", "apple2", "apple3", "cube", "orange", "crackers")   # method.md section 8, paper order


@dataclass(frozen=True)
class ExperimentSetup:
    """What the rig's other components must agree on with the planner's experiment file."""
    path: Path
    name: str
    object_name: str                    # allegro-sim catalogue object
    gravity_palm_m_per_s2: tuple        # the hand's orientation: the sim's physics, the firmware's tau_g
    grasp_posture_rad: tuple | None = None  # [initial] q_rad: allegro-sim's grasp is solved near it
    paper: dict = field(default_factory=dict)  # [paper]: {"theta1": [initial, final], ...} as printed


def read_experiment_file(name_or_path) -> tuple[Path, dict]:
    """(path, parsed TOML) of a built-in experiment name (planner/experiments/NAME.toml) or a file.
    ValueError naming the file (and the built-in names when it does not exist). The planner's
    load_experiment reads its files through this too."""
    path = Path(name_or_path)
    if not path.suffix and not path.is_file():
        # a bare name is a built-in experiment; a file that exists is a file, suffix or not
        path = EXPERIMENTS_DIR / f"{name_or_path}.toml"
    try:
        return path, tomllib.loads(path.read_text())
    except FileNotFoundError:
        known = ", ".join(sorted(p.stem for p in EXPERIMENTS_DIR.glob("*.toml")))
        raise ValueError(f"experiment {path} not found (built-in: {known})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"experiment {path}: not valid TOML ({exc})") from None


def experiment_setup(name_or_path: str) -> ExperimentSetup:
    """Read the experiment file (planner/experiments/NAME.toml or a path) for the rig's settings.
    ValueError naming the problem."""
    path, doc = read_experiment_file(name_or_path)
    name = str(doc.get("name", path.stem))
    g = doc.get("gravity_palm_m_s2", [-9.81, 0.0, 0.0])   # the planner's default: palm up
    if not (isinstance(g, list) and len(g) == 3 and all(isinstance(x, (int, float)) and math.isfinite(x) for x in g)):
        raise ValueError(f"experiment {path}: gravity_palm_m_s2 must be three numbers, got {g!r}")
    # the catalogue object of the case (apple1..3 -> apple), unless the file names one
    obj = str(doc.get("object", {}).get("sim_object", name.rstrip("0123456789")))
    q = doc.get("initial", {}).get("q_rad")
    if q is not None and not (isinstance(q, list) and len(q) == 16
                              and all(isinstance(x, (int, float)) and math.isfinite(x) for x in q)):
        raise ValueError(f"experiment {path}: [initial] q_rad must be 16 numbers, got {q!r}")
    paper = {k: [float(v[0]), float(v[1])] for k, v in doc.get("paper", {}).items()
             if isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v)}
    return ExperimentSetup(path, name, obj, tuple(float(x) for x in g),
                           tuple(float(x) for x in q) if q is not None else None, paper)
