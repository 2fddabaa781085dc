"""Fuzzy Actor-Critic Learning (FACL), section 2 of Souissi & Rezine, after Jouffe (1997).

The learner is a zero-order Takagi-Sugeno system (:mod:`facl_nav.agents.fis`) whose rules
each hold a critic conclusion and a quality for each discrete action, learned by the
paper's actor-critic step. The package, one module a job:

* :mod:`~facl_nav.agents.facl.params`: :class:`FACLParams`, the presets (:data:`PRESETS`,
  :func:`preset`), the greedy readouts' names, the directed-exploration table (24).
* :mod:`~facl_nav.agents.facl.reference`: one time step in plain numpy, readable, with the
  paper's equations (1)-(25) in its docstring; the learner's state
  (:class:`LearnerArrays`).
* :mod:`~facl_nav.agents.facl.kernels`: the same step compiled with numba (``nb_*``), and
  the slots of the parameter vector ``P`` both steps read.
* :mod:`~facl_nav.agents.facl.model`: the agent, :class:`FACL`, with Stable-Baselines3's
  ``learn/predict/save/load``, and its greedy readouts.
* :mod:`~facl_nav.agents.facl.files`: the model file (an ``.npz`` with a JSON header), its
  format version and checks, :class:`FACLFileError`.

Two implementations of one step give the same numbers: a plain-numpy reference
(``fast=False``, readable) and a numba kernel (``fast=True``, the default). Both draw the
exploration vectors ``psi`` from the agent's numpy Generator in the same blocks, and both
sum over the firing rules slot by slot in the same order.

Every name the former module ``facl_nav/agents/facl.py`` made public is imported from here
as before (``from facl_nav.agents.facl import FACL, preset, nb_step, ...``), and so is the
private one that tests read (``_ref_value``; the ``_P_*`` slots are read from
:mod:`~facl_nav.agents.facl.kernels`, where the kernels define them). Names with a leading
underscore are shared between the package's modules only.
"""

from facl_nav.agents.facl.files import FORMAT_VERSION, READABLE_FORMATS, FACLFileError
from facl_nav.agents.facl.kernels import (
    nb_act,
    nb_begin,
    nb_consensus,
    nb_step,
)
from facl_nav.agents.facl.model import (
    FACL,
    NEW_EPISODE_BEARING_JUMP_RAD,
    NEW_EPISODE_GOAL_JUMP_M,
    NEW_EPISODE_SONAR_JUMP_M,
    PSI_BLOCK_NUMBERS,
    observation_batch,
)
from facl_nav.agents.facl.params import (
    DIRECTED_HORIZON,
    GREEDY_READOUTS,
    PARAM_NAMES,
    PRESETS,
    STATEFUL_READOUTS,
    FACLParams,
    directed_table,
    preset,
    replace_params,
)
from facl_nav.agents.facl.reference import (
    LearnerArrays,
    _ref_value,  # noqa: F401  (for the tests)
    consensus_action,
    random_exploration,
    ref_begin,
    ref_step,
)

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
