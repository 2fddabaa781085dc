"""Fuzzy Actor-Critic Learning (FACL): the package of :class:`FACL` (:mod:`.model`).

Every name of the former module ``facl_nav/agents/facl.py`` is importable from here.
"""

from facl_nav.agents.facl.model import _P_1MAVG as _P_1MAVG
from facl_nav.agents.facl.model import _P_ALR as _P_ALR
from facl_nav.agents.facl.model import _P_AVG as _P_AVG
from facl_nav.agents.facl.model import _P_BMAX as _P_BMAX
from facl_nav.agents.facl.model import _P_BMIN as _P_BMIN
from facl_nav.agents.facl.model import _P_DBD as _P_DBD
from facl_nav.agents.facl.model import _P_DEC as _P_DEC
from facl_nav.agents.facl.model import _P_FLOOR as _P_FLOOR
from facl_nav.agents.facl.model import _P_GAMMA as _P_GAMMA
from facl_nav.agents.facl.model import _P_GL as _P_GL
from facl_nav.agents.facl.model import _P_GLA as _P_GLA
from facl_nav.agents.facl.model import _P_GRHO as _P_GRHO
from facl_nav.agents.facl.model import _P_KAPPA as _P_KAPPA
from facl_nav.agents.facl.model import _P_SIZE as _P_SIZE
from facl_nav.agents.facl.model import _P_SP as _P_SP
from facl_nav.agents.facl.model import (
    DIRECTED_HORIZON,
    FACL,
    FORMAT_VERSION,
    GREEDY_READOUTS,
    NEW_EPISODE_BEARING_JUMP_RAD,
    NEW_EPISODE_GOAL_JUMP_M,
    NEW_EPISODE_SONAR_JUMP_M,
    PARAM_NAMES,
    PRESETS,
    PSI_BLOCK_NUMBERS,
    READABLE_FORMATS,
    STATEFUL_READOUTS,
    FACLFileError,
    FACLParams,
    LearnerArrays,
    consensus_action,
    directed_table,
    nb_act,
    nb_begin,
    nb_consensus,
    nb_step,
    observation_batch,
    preset,
    random_exploration,
    ref_begin,
    ref_step,
    replace_params,
)
from facl_nav.agents.facl.model import _ref_value as _ref_value

__all__ = [
    "DIRECTED_HORIZON",
    "FACL",
    "FACLFileError",
    "FACLParams",
    "FORMAT_VERSION",
    "GREEDY_READOUTS",
    "LearnerArrays",
    "NEW_EPISODE_BEARING_JUMP_RAD",
    "NEW_EPISODE_GOAL_JUMP_M",
    "NEW_EPISODE_SONAR_JUMP_M",
    "PARAM_NAMES",
    "PRESETS",
    "PSI_BLOCK_NUMBERS",
    "READABLE_FORMATS",
    "STATEFUL_READOUTS",
    "consensus_action",
    "directed_table",
    "nb_act",
    "nb_begin",
    "nb_consensus",
    "nb_step",
    "observation_batch",
    "preset",
    "random_exploration",
    "ref_begin",
    "ref_step",
    "replace_params",
]
