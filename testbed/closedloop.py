"""The closed loop: a guidance law commanding the JSBSim RLV until touchdown or a time limit.

The guidance runs every `guidance_every` flight-model steps (120 Hz / 4 = 30 Hz by
default) and its commands are held in between, as a flight computer would.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Flight:
    """A flown trajectory: times (s), states (n, 6) in the runway frame, commands (n, 2)
    (alpha, bank in rad), and the touchdown (None if the time limit came first)."""

    t: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    touchdown: object


def fly(sim, guidance, guidance_every=4, t_max_s=600.0):
    """Fly `sim` (testbed.sim.RLVSim) under `guidance` (Sample -> (alpha, bank) rad)."""
    sample = sim.read()
    t, states, commands = [], [], []
    while sim.touchdown is None and sample.t < t_max_s:
        alpha, bank = guidance(sample)
        sim.command(alpha, bank)
        t.append(sample.t)
        states.append(sample.state)
        commands.append((alpha, bank))
        sample = sim.step(guidance_every)
    return Flight(np.array(t), np.array(states), np.array(commands), sim.touchdown)
