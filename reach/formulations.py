"""The reachability formulations: which Hamiltonian post-processing and value projection apply.

Values evolve backward in time from the terminal condition at t = 0 to t = -horizon, with the
Hamiltonian ``H = max_u min_d p.f`` (control maximising) or ``min_u max_d p.f`` (minimising):

* ``brs``: ``dV/dt + H = 0``. V(x, t) = the game value of l(x(0)); the reachable *set* {V <= 0}
  holds the states from which the minimising player forces the state into {l <= 0} at t = 0.
* ``brt``: ``dV/dt + min(0, H) = 0`` (Mitchell et al. 2005). V(x, t) = game value of the minimum of
  l over [t, 0]; the *tube* {V <= 0} holds the states from which the minimising player forces a
  visit to {l <= 0} within the horizon (for Air3D, whose evader control maximises: capture).
* ``viability``: the same PDE as ``brt`` (the SUPMIN form ``dV/dt + min{0, max_u min_d p.f} = 0``
  of the viability / discriminating kernel, Cardaliaguet; Mitchell 2005), read the other way:
  with l >= 0 on the constraint set, {V >= 0} is where the maximising player keeps l >= 0 for the
  whole horizon. Only the sense of ``ValueFunction.contains`` differs from ``brt``.
* ``reach_avoid``: target l (reach {l <= 0}) and constraint g (never enter {g > 0}); after every
  step ``V = max(min(V, l), g)`` with V(x, 0) = max(l, g) (Margellos & Lygeros, IEEE TAC 56(8),
  2011; Fisac et al., HSCC 2015). {V <= 0} holds the states from which the minimising player
  reaches the target within the horizon while staying in {g <= 0}.
"""

from typing import NamedTuple

import numba as nb


class Formulation(NamedTuple):
    tube: bool           # replace H by min(0, H) in the stage kernel
    reach_avoid: bool    # project onto max(min(V, l), g) after each step
    set_sign: int        # -1: the set is {V <= 0}; +1: the set is {V >= 0}


FORMULATIONS = {
    "brs": Formulation(tube=False, reach_avoid=False, set_sign=-1),
    "brt": Formulation(tube=True, reach_avoid=False, set_sign=-1),
    "viability": Formulation(tube=True, reach_avoid=False, set_sign=+1),
    "reach_avoid": Formulation(tube=False, reach_avoid=True, set_sign=-1),
}


@nb.njit(cache=True, error_model="numpy")
def reach_avoid_projection(v, target, constraint):
    """v = max(min(v, target), constraint), in place on flat arrays."""
    for i in range(v.size):
        v[i] = max(min(v[i], target[i]), constraint[i])
