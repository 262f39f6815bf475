"""Simulation speed: raw JSBSim steps of the RLV, the wrapper's stepping, and the
point-mass right-hand side and RK4 step (against its per-stage baseline), measured side by
side in one run.

    python benchmarks/bench_sim.py --json

Each figure is the median over --repeats timed repeats, after a warm-up (numba
compilation, JSBSim loading) that is not timed. Prints one JSON object as its last line.
"""

import argparse
import json
import math
import statistics
import time

import numba as nb
import numpy as np

from testbed.pointmass import derivatives, make_params, rhs, rhs_batch, rk4_step
from testbed.sim import RLVSim
from testbed.units import FPS_PER_KT
from testbed.vehicle import load_vehicle

STATE0 = [8000.0, -20000.0, 0.0, 230 * FPS_PER_KT, math.radians(-9.0), 0.0]


def _median_rate(fn, count, repeats):
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        rates.append(count / (time.perf_counter() - t0))
    return statistics.median(rates)


def bench_steps(steps, repeats, raw):
    """Steps per second of a fresh flight: raw=True times fdm.run() alone (commands fixed,
    nothing else: JSBSim's own stepping); raw=False times RLVSim.step() (the JSBSim step
    plus reading the runway-frame state and the contacts every step)."""
    def run():
        sim = RLVSim(STATE0, alpha0=math.radians(6.0))
        step = sim.fdm.run if raw else sim.step
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        return time.perf_counter() - t0
    run()
    return statistics.median(steps / run() for _ in range(repeats))


@nb.njit(cache=True)
def _rhs_loop(p, state, n):
    acc = 0.0
    for k in range(n):
        d = derivatives(p, state[0], state[3], state[4] + 1e-9 * k, state[5], 0.1, 0.2, -5.0, 3.0)
        acc += d[3]
    return acc


@nb.njit(cache=True)
def _rk4_per_stage(p, state, alpha, bank, wx, wy, dt):
    """The baseline of rk4_step: the same classical RK4 step with `derivatives` at every
    stage, which locates the aero tables' alpha cell and takes the bank's cos and sin each
    time (rk4_step before stop 32 did so; it now computes them once per step)."""
    h, V, gamma, psi = state[0], state[3], state[4], state[5]
    half = 0.5 * dt
    a1, b1, c1, d1, e1, f1 = derivatives(p, h, V, gamma, psi, alpha, bank, wx, wy)
    a2, b2, c2, d2, e2, f2 = derivatives(p, h + half * a1, V + half * d1, gamma + half * e1, psi + half * f1,
                                         alpha, bank, wx, wy)
    a3, b3, c3, d3, e3, f3 = derivatives(p, h + half * a2, V + half * d2, gamma + half * e2, psi + half * f2,
                                         alpha, bank, wx, wy)
    a4, b4, c4, d4, e4, f4 = derivatives(p, h + dt * a3, V + dt * d3, gamma + dt * e3, psi + dt * f3,
                                         alpha, bank, wx, wy)
    w = dt / 6.0
    out = np.empty(6)
    out[0] = h + w * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    out[1] = state[1] + w * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    out[2] = state[2] + w * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
    out[3] = V + w * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
    out[4] = gamma + w * (e1 + 2.0 * e2 + 2.0 * e3 + e4)
    out[5] = psi + w * (f1 + 2.0 * f2 + 2.0 * f3 + f4)
    return out


@nb.njit(cache=True)
def _rk4_loop(p, state, n, per_stage):
    """n RK4 steps of 0.05 s from state (each from the same state, the alpha moved a little
    so that nothing is hoisted out of the loop); returns a sum, so that none is skipped."""
    acc = 0.0
    for k in range(n):
        alpha = 0.1 + 1e-9 * k
        s = (_rk4_per_stage(p, state, alpha, 0.2, -5.0, 3.0, 0.05) if per_stage
             else rk4_step(p, state, alpha, 0.2, -5.0, 3.0, 0.05))
        acc += s[4]
    return acc


def bench_rk4(n, repeats):
    """RK4 steps per second, rk4_step and its per-stage baseline (_rk4_per_stage) in a
    compiled loop, alternating repeat by repeat; their results checked equal first."""
    params, state = make_params(load_vehicle()), np.array(STATE0)
    assert np.array_equal(rk4_step(params, state, 0.1, 0.2, -5.0, 3.0, 0.05),
                          _rk4_per_stage(params, state, 0.1, 0.2, -5.0, 3.0, 0.05))
    _rk4_loop(params, state, 10, False), _rk4_loop(params, state, 10, True)
    rates = {False: [], True: []}
    for _ in range(repeats):
        for per_stage in (False, True):
            t0 = time.perf_counter()
            _rk4_loop(params, state, n, per_stage)
            rates[per_stage].append(n / (time.perf_counter() - t0))
    return statistics.median(rates[False]), statistics.median(rates[True])


def bench_pointmass(n_single, n_batch, repeats):
    params = make_params(load_vehicle())
    state = np.array(STATE0)
    _rhs_loop(params, state, 10)
    rhs(params, state, 0.1, 0.2, -5.0, 3.0)
    single_numba = _median_rate(lambda: _rhs_loop(params, state, n_single), n_single, repeats)
    n_py = max(n_single // 100, 1000)

    def python_calls():
        for _ in range(n_py):
            rhs(params, state, 0.1, 0.2, -5.0, 3.0)
    single_python = _median_rate(python_calls, n_py, repeats)
    rng = np.random.default_rng(0)
    states = np.tile(state, (n_batch, 1)) + rng.normal(0.0, 1.0, (n_batch, 6)) * [500, 500, 500, 20, 0.05, 0.5]
    controls = np.column_stack([rng.uniform(0, 0.35, n_batch), rng.uniform(-1, 1, n_batch)])
    winds = rng.normal(0.0, 10.0, (n_batch, 2))
    rhs_batch(params, states[:10], controls[:10], winds[:10])
    batch = _median_rate(lambda: rhs_batch(params, states, controls, winds), n_batch, repeats)
    return single_numba, single_python, batch


def closed_loop_case(args):
    """Closed-loop stepping against raw JSBSim, measured in this run: runs 0..runs-1 of the
    scenario flown by testbed.flyrun.fly_run with the approach guidance, the safety
    controller and MCAP logging of every guidance step; per repeat, JSBSim steps over the
    runs' whole wall time (set-up, loop, log written and closed), the share of it inside
    JSBSim's own run(), and right after, under the same load, one raw JSBSim flight
    (bench_steps) for that repeat's fraction of raw; then one more, untimed pass with
    SafetyController.decide wrapped in a clock, for the share of the wall time inside the
    controller's decisions and the median decision of these flights; and the loop's floor,
    the same runs with decisions that cost nothing (_free_decisions). The envelope comes from the cache ($GLIDEBACK_CACHE)."""
    import dataclasses
    import tempfile

    from testbed import envelope, scenario
    from testbed.envelope import cache_dir
    from testbed.flyrun import fly_run

    scn = scenario.load(args.scenario)
    raw = dict(scn.raw, guidance=dict(scn.raw["guidance"], nominal="approach"),
               controller=dict(scn.raw["controller"], enabled=True), logging=dict(scn.raw["logging"], mcap=True, every_steps=1))
    scn = dataclasses.replace(scn, raw=raw)
    env, path, _ = envelope.compute_or_load(envelope.Problem.from_scenario(scn), cache_dir(), progress=lambda m: None)
    rates, inside, raws, outcomes = [], [], [], []
    with tempfile.TemporaryDirectory() as out:
        fly_run(scn, 0, out, env, path)  # warm-up: numba compilation
        for _ in range(args.repeats):
            rows = [fly_run(scn, k, out, env, path) for k in range(args.runs)]
            wall = sum(r["wall_s"] for r in rows)
            rates.append(sum(r["steps"] for r in rows) / wall)
            inside.append(sum(r["jsbsim_s"] for r in rows) / wall)
            raws.append(bench_steps(args.steps, 1, raw=True))
            outcomes = [r["outcome"] for r in rows]
        controller_share, decision_us = _controller_share(lambda: [fly_run(scn, k, out, env, path)
                                                                   for k in range(args.runs)])
        free = _free_decisions(lambda: [fly_run(scn, k, out, env, path) for k in range(args.runs)], args)
    fraction = statistics.median(c / r for c, r in zip(rates, raws))
    return {"case": "closed-loop", "scenario": scn.name, "runs_per_repeat": args.runs, "outcomes": outcomes,
            "sim_rate_hz": raw["sim"]["rate_hz"], "guidance_rate_hz": raw["guidance"]["rate_hz"],
            "jsbsim_raw_steps_per_second": round(statistics.median(raws)),
            "closed_loop_steps_per_second": round(statistics.median(rates)),
            "closed_loop_fraction_of_raw": round(fraction, 3),
            "closed_loop_wall_fraction_in_jsbsim": round(statistics.median(inside), 3),
            "closed_loop_wall_fraction_in_controller": round(controller_share, 3),
            "closed_loop_decision_us": round(decision_us, 2),
            "free_decisions_fraction_of_raw": round(free[0], 3),
            "free_decisions_wall_fraction_in_jsbsim": round(free[1], 3),
            "repeats": args.repeats, "statistic": "median"}


def _free_decisions(fly, args):
    """(fraction of raw, share of the wall time in JSBSim) of fly() (a list of results
    rows) with decisions that cost nothing: SafetyController.decide passing the nominal
    command with no reading (margin NaN), each repeat followed by a raw flight as above.
    The loop's own floor (JSBSim, the state read, guidance, logging, the run's set-up):
    what the closed loop would reach with an instantaneous controller, not a flight to
    judge (nothing is guarded)."""
    from testbed.safety import SafetyController

    decide, ratios, inside = SafetyController.decide, [], []
    SafetyController.decide = lambda self, t, s, alpha, bank, attitude=None, wind_fps=(0.0, 0.0): (
        alpha, bank, False, math.nan)
    try:
        for _ in range(args.repeats):
            rows = fly()
            wall = sum(r["wall_s"] for r in rows)
            ratios.append(sum(r["steps"] for r in rows) / wall / bench_steps(args.steps, 1, raw=True))
            inside.append(sum(r["jsbsim_s"] for r in rows) / wall)
    finally:
        SafetyController.decide = decide
    return statistics.median(ratios), statistics.median(inside)


def _controller_share(fly):
    """(share of the wall time of fly() (a list of results rows) spent in
    SafetyController.decide, the median decision in us): the decisions the flights make."""
    from testbed.safety import SafetyController

    decide, spent = SafetyController.decide, []

    def timed(self, *args):
        t0 = time.perf_counter()
        try:
            return decide(self, *args)
        finally:
            spent.append(time.perf_counter() - t0)
    SafetyController.decide = timed
    try:
        rows = fly()
    finally:
        SafetyController.decide = decide
    return sum(spent) / sum(r["wall_s"] for r in rows), statistics.median(spent) * 1e6


def controller_case(args):
    """One safety-controller decision (margin, gradient and optimal command: what
    SafetyController.decide computes every call), side by side with the plain margin query
    Envelope.margin(state) and the worst-wind query, each timed call by call over
    --decisions random states inside the flight domain (on the grids) of the scenario's
    envelope (from the cache, $GLIDEBACK_CACHE), after a warm-up; medians in microseconds.
    Also the decision without the lead (margin, gradient and command at the present state
    alone). On a V-free decomposition, also its baseline in the same run: the same
    decisions with the rule called step by step from Python instead of in one compiled
    call, timed alternating with the compiled decisions state by state
    (decision_alternating_us, decision_call_by_call_us). On either, also the decision and
    the worst-wind query with every compiled kernel called through numba's dispatcher
    (safety.DIRECT_CALLS off: decision_dispatched_us, worst_wind_dispatched_us), timed
    alternating with the shipped calls straight to the compiled functions (the
    *_direct_alternating_us). On an energy-aware envelope, also its baseline in the same run: the decision and
    one reading (the present margin) with every descent flown instead of read from the
    envelope's descent table."""
    from testbed import envelope, scenario
    from testbed.envelope import cache_dir
    from testbed.safety import SafetyController

    scn = scenario.load(args.scenario)
    c = scn.raw["controller"]
    problem = envelope.Problem.from_scenario(scn)
    env, _path, _ = envelope.compute_or_load(problem, cache_dir(), progress=lambda m: None)
    controller = SafetyController(env, problem, c["margin"], c["hysteresis"], c["source"], c["lead_s"],
                                  c["look_ahead_s"])
    d = scn.domain
    ceiling = problem.spec["sixd_max_altitude_ft"] if c["source"] == "6d" else d.max_altitude_ft
    states = np.random.default_rng(0).uniform(
        [0.0, d.min_x_ft, -d.max_abs_y_ft, d.min_speed_fps, d.min_gamma_rad, -math.pi],
        [ceiling, d.max_x_ft, d.max_abs_y_ft, d.max_speed_fps, d.max_gamma_rad, math.pi], (args.decisions, 6))

    def per_call_us(call, *others):
        """Median us of call (and of each of others) over the states, the calls alternating
        state by state so that the machine's drifts fall on all of them alike, and which of
        them reads a state first rotating from state to state: the first to read a state
        waits for its envelope data to come into the caches, about 5 to 10 us of a
        decision, which the others then find there."""
        calls = (call,) + others
        for c in calls:
            c(states[0])  # warm-up: numba compilation
        clock, times = time.perf_counter, [[] for _ in calls]
        for i, s in enumerate(states):
            for j in range(len(calls)):
                k = (i + j) % len(calls)
                t0 = clock()
                calls[k](s)
                times[k].append(clock() - t0)
        medians = [statistics.median(spent) * 1e6 for spent in times]
        return medians[0] if not others else medians

    # one untimed pass over the states first, by a controller of its own: the envelope's
    # arrays are mapped from its file (testbed/arrayfile.py) and a page is read on its first
    # touch, which would fall on the first figure timed (once resident, the pages are shared
    # by every run and worker)
    warm = SafetyController(env, problem, c["margin"], c["hysteresis"], c["source"], c["lead_s"], c["look_ahead_s"])
    for s in states:
        warm.decide(0.0, s, 0.1, 0.0, (0.1, 0.0), (0.0, 0.0))
        warm.worst_wind(s)
        env.margin(s, c["source"])
    # with the actual attitude (alpha 0.1 rad, wings level) and a calm wind, as the flight
    # loop calls it: with [controller] lead_s > 0 a decision reads the envelope twice, three
    # times with look_ahead_s > 0
    decide_us = per_call_us(lambda s: controller.decide(0.0, s, 0.1, 0.0, (0.1, 0.0), (0.0, 0.0)))
    margin_us = per_call_us(lambda s: env.margin(s, c["source"]))
    wind_us = per_call_us(controller.worst_wind)
    result = {"case": "controller", "scenario": scn.name, "source": c["source"], "decisions": args.decisions,
              "decision_us": round(decide_us, 2), "margin_query_us": round(margin_us, 2),
              "worst_wind_us": round(wind_us, 2), "lead_s": controller.lead_s, "decision_target_us": 20.0,
              "numba_threads": nb.get_num_threads(), "statistic": "median"}
    # the same evaluation without the lead: margin, gradient and command at the present
    # state alone (what the issue names a decision; the lead's prediction is on top of it)
    plain = SafetyController(env, problem, c["margin"], c["hysteresis"], c["source"], 0.0, 0.0)
    result["decision_without_lead_us"] = round(per_call_us(lambda s: plain.decide(0.0, s, 0.1, 0.0)), 2)
    if controller._fused or controller._present is not None:
        # the compiled decision called straight (SafetyController._compiled_decision)
        # against its call through numba's dispatcher, alternating state by state
        from testbed import safety

        dispatched = SafetyController(env, problem, c["margin"], c["hysteresis"], c["source"], c["lead_s"],
                                      c["look_ahead_s"])
        safety.DIRECT_CALLS = False
        try:  # its first calls bind its kernels: the dispatchers
            dispatched.decide(0.0, states[0], 0.1, 0.0, (0.1, 0.0), (0.0, 0.0))
            dispatched.policy.forget()  # so that worst_wind calls (and binds) its own kernel
            dispatched.worst_wind(states[0])
        finally:
            safety.DIRECT_CALLS = True
        bound = list(dispatched.policy._entries.values())
        assert all(isinstance(k, nb.core.dispatcher.Dispatcher) for k in bound), bound
        direct, through = per_call_us(lambda s: controller.decide(0.0, s, 0.1, 0.0, (0.1, 0.0), (0.0, 0.0)),
                                      lambda s: dispatched.decide(0.0, s, 0.1, 0.0, (0.1, 0.0), (0.0, 0.0)))
        result["decision_direct_alternating_us"] = round(direct, 2)
        result["decision_dispatched_us"] = round(through, 2)
        direct, through = per_call_us(controller.worst_wind, dispatched.worst_wind)
        result["worst_wind_direct_alternating_us"] = round(direct, 2)
        result["worst_wind_dispatched_us"] = round(through, 2)
    if controller._fused:
        # a V-free decomposition: its baseline in the same run, the same rule call by call
        # from Python (the 6D envelope's path; stop 29's for every V-free envelope, whose
        # calls went through numba's dispatcher: since stop 31 they are made straight, so
        # decision_call_by_call_us is not stop 30's), the two alternating state by state
        baseline = SafetyController(env, problem, c["margin"], c["hysteresis"], c["source"], c["lead_s"],
                                    c["look_ahead_s"])
        baseline._fused = False
        fused, call_by_call = per_call_us(lambda s: controller.decide(0.0, s, 0.1, 0.0, (0.1, 0.0), (0.0, 0.0)),
                                          lambda s: baseline.decide(0.0, s, 0.1, 0.0, (0.1, 0.0), (0.0, 0.0)))
        result["decision_alternating_us"] = round(fused, 2)
        result["decision_call_by_call_us"] = round(call_by_call, 2)
    if controller._present is not None:
        # energy-aware: the same decisions and readings with every descent flown (the
        # readings before the descent table, testbed.descent_table), in this run
        from testbed.energy_read import margin_one

        flown = envelope.energy_read_args(env, tabled=False)
        baseline = SafetyController(env, problem, c["margin"], c["hysteresis"], c["source"], c["lead_s"],
                                    c["look_ahead_s"])
        # swapped before any call: the kernels bind (safety._direct) on the flown arguments
        assert not baseline.policy._entries and baseline._tail is None
        baseline.policy._energy = flown
        result["decision_flown_descents_us"] = round(per_call_us(
            lambda s: baseline.decide(0.0, s, 0.1, 0.0, (0.1, 0.0), (0.0, 0.0))), 2)
        for name, energy in (("reading_us", env._energy_args), ("reading_flown_descents_us", flown)):
            work, plan = np.empty(6), np.zeros(5)  # each its own warm start
            result[name] = round(per_call_us(lambda s, e=energy, w=work, p=plan: margin_one(s, env._fast_sign, e, w, p,
                                                                                          -math.inf)), 2)
    return result


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print only the JSON result line")
    parser.add_argument("--case", choices=("sim", "closed-loop", "controller"), default="sim", help="sim: raw JSBSim, the wrapper and the point-mass model; closed-loop: fly_run against raw JSBSim; controller: one safety-controller decision against the plain margin query")
    parser.add_argument("--steps", type=int, default=12000, help="JSBSim steps per repeat (12,000 = 100 s of flight)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--scenario", default="scenarios/quickstart.toml", help="closed-loop: the scenario whose runs are flown; controller: whose envelope is queried")
    parser.add_argument("--runs", type=int, default=3, help="closed-loop: runs per repeat")
    parser.add_argument("--decisions", type=int, default=20000, help="controller: random states timed, one decision each")
    args = parser.parse_args()
    if args.case in ("closed-loop", "controller"):
        result = (closed_loop_case if args.case == "closed-loop" else controller_case)(args)
        if not args.json:
            for k, v in result.items():
                print(f"{k:45s} {v}")
        print(json.dumps(result))
        return
    raw = bench_steps(args.steps, args.repeats, raw=True)
    wrapped = bench_steps(args.steps, args.repeats, raw=False)
    single_numba, single_python, batch = bench_pointmass(2_000_000, 1_000_000, args.repeats)
    rk4, rk4_per_stage = bench_rk4(500_000, args.repeats)
    result = {
        "case": "sim",
        "jsbsim_raw_steps_per_second": round(raw),
        "wrapper_steps_per_second": round(wrapped),
        "wrapper_fraction_of_raw": round(wrapped / raw, 3),
        "pointmass_rhs_per_second_single_numba": round(single_numba),
        "pointmass_rhs_per_second_single_python_call": round(single_python),
        "pointmass_rhs_per_second_vectorised": round(batch),
        "pointmass_rk4_steps_per_second": round(rk4),
        "pointmass_rk4_per_stage_baseline_steps_per_second": round(rk4_per_stage),
        "numba_threads": nb.get_num_threads(),
        "repeats": args.repeats,
        "statistic": "median",
    }
    if not args.json:
        for k, v in result.items():
            print(f"{k:45s} {v}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
