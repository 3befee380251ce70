"""Cost terms as small composable units, selected by name from a list in the config.

One module per family, all registered in the one registry of :mod:`.base` when this package
is imported (so a name means the same class whatever imports first):

- :mod:`.base`: :class:`Rollout`, :class:`CostContext`, :class:`CostTerm`,
  :func:`register_cost` / :data:`COST_TERMS`, :func:`build_costs`, :func:`total_cost`,
  :class:`CostManager` (the sum, and each term's share of it);
- :mod:`.task`: ``pose`` (eq. 20/21), ``task_pose`` (the same term in the controller),
  ``equilibrium`` (eq. 22);
- :mod:`.limits`: ``joint_limits``, ``velocity``, ``stop``;
- :mod:`.mobile`: ``base_goal`` (eq. 23), ``coordination`` (mobile only);
- :mod:`.energy`: ``energy`` (eq. 28-31, the controller's potential field);
- :mod:`.motion`: ``terminal_pose`` (eq. 19's terminal cost), ``straight_line``,
  ``base_smoothness`` (motion quality, issue 17; ``docs/motion.md``);
- :mod:`.obstacle`: ``obstacle`` (robot spheres against the world file's primitives) and
  ``self_collision`` (sphere pairs of the arm), issue 11; ``docs/obstacles.md``;
- :mod:`.trackability`: ``trackability`` (reference accelerations beyond the controller's
  bound, the planner's view of the low level), issue 11; ``docs/trackability.md``.

Users add a term with :func:`register_cost` (a new, unused name) and list it under ``costs``.
"""

from .base import (COST_TERMS, CostContext, CostManager, CostTerm, Rollout, build_costs,
                   register_cost, total_cost)
from .energy import EnergyCost
from .limits import JointLimitCost, StopCost, VelocityCost
from .mobile import BaseGoalCost, CoordinationCost
from .motion import BaseSmoothnessCost, StraightLineCost, TerminalPoseCost
from .obstacle import ObstacleCost, SelfCollisionCost
from .task import EquilibriumCost, PoseCost, TaskPoseCost
from .trackability import TrackabilityCost

__all__ = ['BaseGoalCost', 'BaseSmoothnessCost', 'build_costs', 'COST_TERMS',
           'CoordinationCost', 'CostContext', 'CostManager', 'CostTerm', 'EnergyCost',
           'EquilibriumCost', 'JointLimitCost', 'ObstacleCost', 'PoseCost', 'register_cost',
           'Rollout', 'SelfCollisionCost', 'StopCost', 'StraightLineCost', 'TaskPoseCost',
           'TerminalPoseCost', 'total_cost', 'TrackabilityCost', 'VelocityCost']
