"""The reach-avoid fast envelope against the independent flare-policy search
(testbed.landing_search), per scheme and grid size.

    NUMBA_NUM_THREADS=1 python benchmarks/verify_fast_envelope.py scenarios/quickstart.toml \
        --sizes 21,31,41 --schemes first_order,weno5 [--samples 4000]

For random states of the flight domain (uniform in h, V, gamma; fixed seed) it reports:
`landable` (share the policy search lands: an inner approximation of the true basin),
`inside` (share the envelope calls inside), `missed` (landable states the envelope calls
outside: should tend to 0 under refinement, since the true basin contains every landable
state) and `unconfirmed` (inside but not landable by the family: the policy family is
small, so this need not vanish). One JSON object per (scheme, size), then a summary.
"""

import argparse
import dataclasses
import json
import time

import numpy as np

import reach
from testbed import envelope
from testbed.landing_search import landable
from testbed.scenario import load

INTEGRATOR = {"first_order": "tvd_rk1", "eno2": "tvd_rk2", "eno3": "tvd_rk3", "weno5": "tvd_rk3"}


def fast_value(problem, scheme):
    """The reach-avoid fast value function of `problem` with `scheme`, and the fast grid's stretches."""
    system, grid, target, constraint = envelope.fast_reach_avoid(problem)
    options = envelope._solver_options(problem, True, scheme=scheme)
    vf = reach.solve(system, grid, target, None, formulation="reach_avoid", constraint=constraint,
                     integrator=INTEGRATOR[scheme], **options)
    return vf, envelope.stretches(problem, ("h", "V", "gamma"), True, stretch_gamma=True)


def sample_states(problem, n, seed=0):
    d = problem.domain
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0.0, d.max_altitude_ft, n), rng.uniform(d.min_speed_fps, d.max_speed_fps, n),
                            rng.uniform(d.min_gamma_rad, d.max_gamma_rad, n)])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario")
    parser.add_argument("--sizes", default="21,31,41")
    parser.add_argument("--schemes", default="first_order,weno5")
    parser.add_argument("--samples", type=int, default=4000)
    args = parser.parse_args()
    base = envelope.Problem.from_scenario(load(args.scenario))
    states = sample_states(base, args.samples)
    started = time.perf_counter()
    ok = landable(base.point_mass(), states, base.domain, base.touchdown, base.domain.max_altitude_ft)
    print(json.dumps(dict(reference="landing_search", samples=args.samples, landable=float(ok.mean()),
                          seconds=round(time.perf_counter() - started, 2))), flush=True)
    for scheme in args.schemes.split(","):
        for n in (int(s) for s in args.sizes.split(",")):
            spec = dict(base.spec, fast_grid=[n, n, n], scheme=scheme)
            problem = dataclasses.replace(base, spec=spec)
            started = time.perf_counter()
            vf, scales = fast_value(problem, scheme)
            seconds = time.perf_counter() - started
            q = states.copy()
            q[:, 0] = envelope.to_grid(q[:, 0], *scales[0])
            q[:, 2] = envelope.to_grid(q[:, 2], *scales[2])
            inside = vf.value(q) <= 0.0
            print(json.dumps(dict(scheme=scheme, grid=n, inside=float(inside.mean()),
                                  missed=float((ok & ~inside).sum() / max(ok.sum(), 1)),
                                  unconfirmed=float((inside & ~ok).sum() / max(inside.sum(), 1)),
                                  horizon_s=vf.metadata["horizon"], converged=vf.metadata.get("converged"),
                                  seconds=round(seconds, 1))), flush=True)


if __name__ == "__main__":
    main()
