"""The search core: sites and pools, candidates, constraints, selections, the scorer contract,
the plug-in registry and shared file helpers.  Torch-light: no model code lives here."""

from placement.core.candidates import Candidate
from placement.core.constraints import Constraints, Group
from placement.core.errors import CorruptFileError, ImuoptError, IncompatibleError, InputError
from placement.core.metric_names import METRICS, SUMMARY_METRICS
from placement.core.scoring import Cost, ModelScorer, PoseModel, Scorer
from placement.core.selection import Selection
from placement.core.sites import JOINT_NAMES, PRESETS, SMPL_SITES, Site, SitePool

__all__ = [
    "Candidate",
    "Constraints",
    "CorruptFileError",
    "Cost",
    "Group",
    "ImuoptError",
    "IncompatibleError",
    "InputError",
    "JOINT_NAMES",
    "METRICS",
    "ModelScorer",
    "PRESETS",
    "PoseModel",
    "SMPL_SITES",
    "SUMMARY_METRICS",
    "Scorer",
    "Selection",
    "Site",
    "SitePool",
]
