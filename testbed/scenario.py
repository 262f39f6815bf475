"""Scenario files: TOML with the unit in every key's name, validated on load.

Every key is declared once in SCHEMA with its type, default, allowed range and meaning;
`load(path)` rejects unknown keys (and unit-less spellings of known ones), wrong types and
out-of-range values with an InputError naming the file, the key and what was expected,
then converts everything to the project's internal units (ft, s, rad) once, here.
`glideback scenario-keys` prints the schema (the reference for every key).
"""

import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from testbed.constraints import Cones, FlightDomain, TouchdownLimits
from testbed.errors import InputError
from testbed.geodesy import Runway
from testbed.units import FPS_PER_KT, RAD_PER_DEG
from testbed.winds import WindProfile, load_profile

PROJECT_ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Key:
    """One scenario key: its type ('float', 'int', 'bool', 'str', or 'gridN': N point
    counts), default, closed range [lo, hi] for numbers and point counts, or the allowed
    values of a string (empty: any), and what it means."""

    kind: str
    default: object
    allowed: tuple
    doc: str


def _f(default, lo, hi, doc):
    return Key("float", default, (lo, hi), doc)


# The defaults of [envelope] slow_speed_axis and gamma_state_below_ft and [controller]
# look_ahead_s follow the formulation (None in SCHEMA; filled by _fill_dependent_defaults):
# a reach-avoid scenario that leaves them out gets the configuration the campaigns measured
# best, not the one that lands least. careless-pilot.toml (200 runs, seed 11, docs/
# envelope.md and docs/controller.md): the V-free slow problem lands 35; the energy-aware one
# 198 with the terminal march below 120 ft (144 before it and the plan's bank rules); its
# controller lands 6, 105, 121 and 126 with look-aheads of 0, 2, 3 and 4 s (3 s, as the
# shipped scenarios: 4 s landed 5 more, inside the noise of 200 runs, and took 1.5 s more
# of each flight from the pilot).
ENERGY_GAMMA_STATE_BELOW_FT = 120.0
ENERGY_LOOK_AHEAD_S = 3.0
# [envelope] long_margin_ft and heading_margin_deg likewise: the energy-aware envelope aims
# its touchdowns this far short of the box's far end and this much inside the heading limit
# (landings are judged on the whole box and limit). careless-pilot.toml (200 runs each,
# sampled and worst-case winds, docs/envelope.md): of stop 23's misses with neither, 13 of 15
# (seeds 11 to 13) were touchdowns 102 to 128 ft long (the plan floats long for sink margin,
# and JSBSim's attitude lag adds to the float); with 25 ft alone 1,590 of 1,600 landed
# (seeds 11 to 14) against 1,581, and 5 of its 10 misses were headings of 10.3 to 12.5 deg
# (the inner loop rolls out of the last turn after the plan's wings-level height). With
# both, seeds 11 to 16: 2,395 of 2,400 against 2,375; on seeds 15 and 16, flown after the
# choice, 798 against 794 of 800.
ENERGY_LONG_MARGIN_FT = 25.0
ENERGY_HEADING_MARGIN_DEG = 2.5


SCHEMA = {
    "": {
        "name": Key("str", "", (), "a short name for the scenario (defaults to the file name)"),
        "description": Key("str", "", (), "free text"),
    },
    "vehicle": {
        "folder": Key("str", "aircraft/rlv", (), "JSBSim aircraft folder holding rlv.xml, relative to the project root or to the scenario file"),
    },
    "runway": {
        "latitude_deg": _f(28.6150, -89.0, 89.0, "geodetic latitude of the threshold"),
        "longitude_deg": _f(-80.6945, -180.0, 360.0, "longitude of the threshold"),
        "elevation_ft": _f(10.0, -1500.0, 15000.0, "threshold elevation above the ellipsoid"),
        "heading_deg": _f(150.0, -360.0, 360.0, "true heading of the landing direction"),
    },
    "wind": {
        "profile": Key("str", "default", (), "'default' (the shipped table) or a CSV file with altitude_ft, mean_wx_fps, mean_wy_fps, sigma_wx_fps, sigma_wy_fps, relative to the scenario file"),
        "bound_sigmas": _f(2.0, 0.0, 6.0, "the envelope's wind bound is mean +/- this many sigma at each altitude"),
    },
    "flight_domain": {
        "min_altitude_ft": _f(0.0, 0.0, 0.0, "the runway: the domain's floor is h = 0"),
        "max_altitude_ft": _f(35000.0, 500.0, 60000.0, "ceiling of the flight domain"),
        "min_x_ft": _f(-10000.0, -200000.0, -200.0, "domain limit along the runway axis, before the threshold"),
        "max_x_ft": _f(10000.0, 200.0, 200000.0, "domain limit along the runway axis, past the threshold"),
        "max_abs_y_ft": _f(10000.0, 200.0, 200000.0, "cross-track half-width of the domain"),
        "min_speed_kt": _f(150.0, 80.0, 400.0, "slowest airspeed allowed anywhere (stall margin)"),
        "max_speed_kt": _f(300.0, 100.0, 500.0, "fastest airspeed allowed anywhere"),
        "min_gamma_deg": _f(-60.0, -89.0, 0.0, "steepest descent allowed"),
        "max_gamma_deg": _f(60.0, 0.0, 89.0, "steepest climb allowed"),
    },
    "controls": {
        "min_alpha_deg": _f(0.0, -5.0, 25.0, "smallest angle of attack the guidance may command"),
        "max_alpha_deg": _f(20.0, -5.0, 25.0, "largest angle of attack the guidance may command"),
        "max_bank_deg": _f(60.0, 0.0, 80.0, "largest wind-axis bank, either side"),
    },
    "touchdown": {
        "max_sink_fps": _f(20.0, 0.0, 100.0, "sink rate at touchdown, at most"),
        "min_speed_kt": _f(150.0, 50.0, 400.0, "airspeed at touchdown, at least"),
        "max_speed_kt": _f(220.0, 50.0, 400.0, "airspeed at touchdown, at most"),
        "half_length_ft": _f(100.0, 1.0, 10000.0, "touchdown box: |x| at most"),
        "half_width_ft": _f(100.0, 1.0, 10000.0, "touchdown box: |y| at most"),
        "max_heading_deg": _f(10.0, 0.0, 180.0, "touchdown heading error |psi| at most"),
    },
    "envelope": {
        "formulation": Key("str", "reach-avoid", ("reach-avoid", "paper"), "'reach-avoid' (reach the touchdown set while staying in the flight domain, to convergence) or 'paper' (SUPMIN viability with the paper's horizons and 5 x 5 control grid)"),
        "fast_grid": Key("grid3", [30, 30, 30], (8, 201), "points along (h, V, gamma) of the fast problem"),
        "slow_grid": Key("grid4", [30, 30, 30, 30], (8, 121), "points along (h, x, y, psi) of the slow problem"),
        "sixd_grid": Key("grid6", [], (6, 31), "points along (h, x, y, V, gamma, psi) of the direct 6D check; empty: no 6D"),
        "sixd_max_altitude_ft": _f(3000.0, 500.0, 60000.0, "ceiling of the 6D check's domain (the decomposition covers the full domain)"),
        "altitude_stretch_ft": _f(1000.0, 0.0, 100000.0, "reach-avoid grids are uniform in s asinh(h / s): cells of about dh near the runway, growing as sqrt(1 + (h/s)^2) above; 0 = uniform (the paper's grids are always uniform)"),
        "fast_altitude_stretch_ft": _f(1000.0, 0.0, 100000.0, "the same stretch for the fast problem's h axis. A state within the lowest cell is judged as if it had that cell's height left to flare in; finer cells there (a smaller stretch) starve the slow problem of fast-safe pseudo-controls higher up on grids this machine affords (see the README)"),
        "position_stretch_ft": _f(500.0, 0.0, 100000.0, "the same stretch for x and y around the touchdown box; 0 = uniform"),
        "gamma_stretch_deg": _f(3.0, 0.0, 90.0, "reach-avoid fast grid: gamma is stretched like altitude, finest around gamma_stretch_centre_deg, so that the touchdown flight-path angles are resolved; 0 = uniform"),
        "gamma_stretch_centre_deg": _f(-2.0, -60.0, 60.0, "where the gamma stretch is finest (a touchdown glide angle)"),
        "flare_hold_s": _f(8.0, 0.0, 120.0, "reach-avoid slow problem: besides quasi-steady glides, a descending (V, gamma) of the fast safe set is a pseudo-control where it reaches the ground within this time (a flare is held for seconds, not for the slow time scale)"),
        "flare_min_sink_fps": _f(8.0, 0.0, 100.0, "reach-avoid slow problem: the flare pseudo-controls sink at least this fast (a floating flare at gamma near 0 is left out: conservative, and it keeps the slow march's numerical dissipation, which grows with the fastest ground speed per foot of descent, in check)"),
        "slow_speed_axis": Key("bool", None, (), "reach-avoid slow problem: carry the airspeed V as a state of the slow problem (testbed.energy_slow: (x, y, psi, V) marched in height, flight-path and bank pseudo-controls, the drag evolving V), so that the slow value accounts for the energy the distance to go can dissipate; false: V is a free pseudo-control (the quasi-steady glides and flare pairs). Default: true with formulation 'reach-avoid', false with 'paper' (its SUPMIN slow problem has no V axis)"),
        "gamma_state_below_ft": _f(None, 0.0, 60000.0, "energy-aware slow problem (slow_speed_axis): below this height the flight-path angle is a state of the march too (testbed.energy_terminal: (x, y, psi, V, gamma), target gamma flown by the controller's law), so the plan pulls up in the time the vehicle needs instead of switching gamma for free at each band top; at or above [flight_domain] max_altitude_ft the whole value is 6-D (scenarios/quickstart-6d.toml; each such band costs about as many gamma nodes times a 4-D band); 0 = off. Default: " f"{ENERGY_GAMMA_STATE_BELOW_FT:g} with the energy-aware slow problem (slow_speed_axis and reach-avoid), else 0"),
        "gamma_state_min_deg": _f(-11.5, -60.0, -10.0, "the terminal march's gamma axis (gamma_state_below_ft) runs from this flight-path angle up to testbed.energy_terminal's top (-1 deg) in its steps (1.5 deg), so it must be a whole number of steps below the top; a state steeper than the axis is outside. The default serves a march near the ground; one carried up to the steep glides needs them on the axis (scenarios/quickstart-6d.toml)"),
        "long_margin_ft": _f(None, 0.0, 10000.0, "reach-avoid: the envelope's touchdown target ends this far short of the box's far end (x from -[touchdown] half_length_ft to half_length_ft - long_margin_ft), while every landing is still judged on the whole box: the vehicle floats longer than the point-mass plan (JSBSim's attitude lag), so the certified touchdowns keep room for it. Default: " f"{ENERGY_LONG_MARGIN_FT:g} with the energy-aware slow problem (slow_speed_axis and reach-avoid), else 0"),
        "heading_margin_deg": _f(None, 0.0, 180.0, "reach-avoid: the envelope's touchdown target asks for a heading within [touchdown] max_heading_deg - heading_margin_deg, while every landing is still judged on max_heading_deg: the inner loop rolls out of the last turn after the plan's wings-level height and the heading moves on, so the certified touchdowns keep room for it. Default: " f"{ENERGY_HEADING_MARGIN_DEG:g} with the energy-aware slow problem (slow_speed_axis and reach-avoid), else 0"),
        "wings_level_below_ft": _f(40.0, 0.0, 2000.0, "energy-aware slow problem (slow_speed_axis): a band of the march that ends below this height is flown wings level: wing-tip clearance (a tip is below the gear beyond about 36 deg of bank), and the inner loop needs about 1.2 s to roll out of 60 deg, 20 to 35 ft on the final"),
        "band_fraction": _f(0.4, 0.01, 1.0, "reach-avoid slow problem: the height march's bands are at most this fraction of the height (and at least 20 ft); each band holds its control and costs one interpolation"),
        "scheme": Key("str", "weno5", ("first_order", "eno2", "eno3", "weno5"), "upwind scheme of the fast and slow problems"),
        "sixd_scheme": Key("str", "first_order", ("first_order", "eno2", "eno3", "weno5"), "upwind scheme of the 6D check"),
        "cfl": _f(0.75, 0.05, 1.0, "CFL number"),
        "fast_horizon_s": _f(6.0, 0.1, 600.0, "paper formulation: horizon of the fast problem"),
        "slow_horizon_s": _f(20.0, 0.1, 3600.0, "paper formulation: horizon of the slow problem"),
        "convergence_tolerance": _f(1e-3, 1e-7, 0.1, "reach-avoid: stop when the value changes by less than this over a window"),
        "convergence_window_s": _f(5.0, 0.1, 600.0, "reach-avoid: the window of simulated time the change is measured over"),
        "max_horizon_s": _f(1500.0, 1.0, 36000.0, "reach-avoid: give up converging after this much simulated time"),
    },
    "wind_sampling": {
        "mode": Key("str", "sampled", ("sampled", "worst-case", "mean", "calm"), "the wind each run flies: 'sampled' (a seeded smooth profile about the mean, testbed.winds), 'worst-case' (the envelope's optimal disturbance inside the bound, every guidance step), 'mean' (the profile's mean) or 'calm'"),
        "clip_to_bound": Key("bool", True, (), "sampled winds are clipped to the envelope's bound (mean +/- bound_sigmas sigma); false lets them go beyond it"),
        "sample_sigmas": _f(1.0, 0.0, 6.0, "sampled profiles: standard deviations of the draw about the mean (1 = the table's sigma)"),
        "turbulence": Key("str", "none", ("none", "light", "moderate", "severe"), "MIL-F-8785C turbulence added by JSBSim on top of the profile"),
    },
    "initial": {
        "distribution": Key("str", "inside", ("box", "inside", "outside", "boundary"), "initial states: uniform in the box below ('box'), or drawn from the box and kept when inside the envelope with at least `margin` ('inside'), outside it by at least `margin` ('outside'), or within `boundary_band` of its boundary ('boundary')"),
        "margin": _f(0.05, 0.0, 1.0, "inside/outside: the envelope margin (dimensionless) the start must clear"),
        "boundary_band": _f(0.02, 0.0, 1.0, "boundary: |margin| at most this"),
        "min_altitude_ft": _f(1500.0, 0.0, 60000.0, "initial-state box: lowest h"),
        "max_altitude_ft": _f(3000.0, 0.0, 60000.0, "initial-state box: highest h"),
        "min_x_ft": _f(-9000.0, -200000.0, 200000.0, "initial-state box: x from"),
        "max_x_ft": _f(-5000.0, -200000.0, 200000.0, "initial-state box: x to"),
        "min_y_ft": _f(-1000.0, -200000.0, 200000.0, "initial-state box: y from"),
        "max_y_ft": _f(1000.0, -200000.0, 200000.0, "initial-state box: y to"),
        "min_speed_kt": _f(200.0, 80.0, 500.0, "initial-state box: airspeed from"),
        "max_speed_kt": _f(250.0, 80.0, 500.0, "initial-state box: airspeed to"),
        "min_gamma_deg": _f(-20.0, -89.0, 89.0, "initial-state box: flight-path angle from"),
        "max_gamma_deg": _f(-10.0, -89.0, 89.0, "initial-state box: flight-path angle to"),
        "min_heading_deg": _f(-20.0, -180.0, 180.0, "initial-state box: heading from"),
        "max_heading_deg": _f(20.0, -180.0, 180.0, "initial-state box: heading to"),
        "max_draws": Key("int", 200000, (1, 100000000), "inside/outside/boundary: give up (an error naming this key) after this many rejected draws"),
    },
    "guidance": {
        "nominal": Key("str", "approach", ("approach", "pilot", "hold"), "the nominal guidance: 'approach' (glide slope, flare, centreline), 'pilot' (careless: random commands held for random intervals) or 'hold' (constant commands)"),
        "rate_hz": _f(30.0, 1.0, 1000.0, "guidance and safety-controller rate (a divisor of [sim] rate_hz)"),
        "pilot_min_hold_s": _f(1.0, 0.01, 600.0, "pilot: shortest time a command is held"),
        "pilot_max_hold_s": _f(8.0, 0.01, 600.0, "pilot: longest time a command is held"),
        "hold_alpha_deg": _f(8.0, -5.0, 25.0, "hold: the constant angle of attack"),
        "hold_bank_deg": _f(0.0, -80.0, 80.0, "hold: the constant wind-axis bank"),
    },
    "controller": {
        "enabled": Key("bool", True, (), "the least-restrictive safety controller on or off"),
        "compare_without": Key("bool", False, (), "also fly every run with the controller off: the same start, wind and nominal commands (run K's draws depend on (seed, K) alone), a paired comparison stored beside the runs (the store's table runs_without_controller, logs under runs-without-controller/) and reported with them; needs enabled = true"),
        "source": Key("str", "decomposition", ("decomposition", "6d"), "which envelope the controller guards: the two-time-scale decomposition or the direct 6D value function"),
        "margin": _f(0.05, 0.0, 1.0, "take over when the state's envelope margin (dimensionless) falls below this"),
        "hysteresis": _f(0.02, 0.0, 1.0, "hand back only when the margin is above margin + hysteresis"),
        "lead_s": _f(0.6, 0.0, 5.0, "the attitude loop's latency the controller compensates: it commands the optimal control at the state predicted this far ahead, the present attitude's motion carried on by the vehicle's inner loop (testbed.safety.predict), and takes over when the margin there or now is below its margin"),
        "look_ahead_s": _f(None, 0.0, 30.0, "also take over when the margin is below the threshold where the nominal command, held this long from the lead's predicted state, would take the vehicle (0: off). Default: " f"{ENERGY_LOOK_AHEAD_S:g} on an energy-aware envelope ([envelope] slow_speed_axis and reach-avoid), else 0"),
    },
    "sim": {
        "rate_hz": _f(120.0, 30.0, 2000.0, "JSBSim integration rate"),
        "max_time_s": _f(900.0, 1.0, 36000.0, "simulated-time limit of one run (then it ends as a failure)"),
        "max_wall_s": _f(600.0, 1.0, 86400.0, "wall-clock limit of one run (then it ends as an error)"),
    },
    "campaign": {
        "runs": Key("int", 24, (1, 10000000), "number of runs"),
        "seed": Key("int", 1, (0, 2**63 - 1), "the campaign seed: run K draws its initial state and wind from (seed, K) alone"),
    },
    "logging": {
        "mcap": Key("bool", True, (), "write run-K.mcap per run"),
        "rerun": Key("bool", True, (), "write the campaign's rerun recording (every run)"),
        "every_steps": Key("int", 1, (1, 100000), "log every this many guidance steps"),
    },
    "cluster": {
        "tls_ca_file": Key("str", "", (), "Dask over TLS (--scheduler tls://...): the PEM certificate of the authority that signed the scheduler's and workers' certificates, absolute or relative to the scenario file; empty: Dask's own config (distributed.comm.tls.ca-file)"),
        "tls_cert_file": Key("str", "", (), "Dask over TLS: this client's PEM certificate (it may hold the key too); empty: distributed.comm.tls.client.cert"),
        "tls_key_file": Key("str", "", (), "Dask over TLS: this client's PEM private key, when not in tls_cert_file; empty: distributed.comm.tls.client.key"),
        "no_workers_timeout_s": _f(300.0, 1.0, 86400.0, "a campaign on a Dask cluster stops (finished runs kept, exit 75: resume it) once the cluster has had no worker for this long"),
    },
    "cones": {
        "sink_s": _f(5.0, 0.01, 1000.0, "sink-rate cone: sink <= max_sink + h / sink_s, so the allowed sink grows by 1 ft/s for every sink_s ft of height"),
        "speed_ft_per_kt": _f(50.0, 0.01, 100000.0, "speed cone: V <= max touchdown speed + h / speed_ft_per_kt"),
        "x_ft_per_ft": _f(6.0, 0.0, 100.0, "touchdown-box cone along x: |x| <= half_length + x_ft_per_ft * h"),
        "y_ft_per_ft": _f(3.0, 0.0, 100.0, "touchdown-box cone across: |y| <= half_width + y_ft_per_ft * h"),
        "heading_deg_per_ft": _f(0.05, 0.0, 10.0, "heading cone: |psi| <= max_heading + heading_deg_per_ft * h"),
    },
}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario in internal units. `raw` keeps the file's values (with their
    units) for the record; `source` is the file, `text` the file's text as parsed.
    `wind` is the wind profile read at load (a WindProfile; wind_profile names it:
    "default" or the CSV's path), so that a Scenario sent to a worker on another host
    needs neither the scenario file nor the CSV there."""

    name: str
    source: Path
    text: str
    vehicle_xml: Path
    runway: Runway
    wind_profile: str
    wind: WindProfile
    wind_bound_sigmas: float
    domain: FlightDomain
    touchdown: TouchdownLimits
    cones: Cones
    envelope: dict
    raw: dict
    tls_files: dict = field(default_factory=dict)  # [cluster] keys given, as absolute paths

    @property
    def sha256(self):
        """The SHA-256 of the scenario's text (UTF-8): the digest of the file it was read from."""
        return hashlib.sha256(self.text.encode()).hexdigest()


def _fill_dependent_defaults(out):
    """Fill the keys left None by validate's defaults (see ENERGY_GAMMA_STATE_BELOW_FT)."""
    e, c = out["envelope"], out["controller"]
    if e["slow_speed_axis"] is None:
        e["slow_speed_axis"] = e["formulation"] == "reach-avoid"
    energy = e["slow_speed_axis"] and e["formulation"] == "reach-avoid"
    for table, key, value in ((e, "gamma_state_below_ft", ENERGY_GAMMA_STATE_BELOW_FT),
                              (c, "look_ahead_s", ENERGY_LOOK_AHEAD_S),
                              (e, "long_margin_ft", ENERGY_LONG_MARGIN_FT),
                              (e, "heading_margin_deg", ENERGY_HEADING_MARGIN_DEG)):
        if table[key] is None:
            table[key] = value if energy else 0.0


def _check_gamma_axis(path, lo_deg):
    """[envelope] gamma_state_min_deg must put the terminal march's gamma axis on its steps."""
    from testbed.energy_terminal import GAMMA_HI_DEG, GAMMA_STEP_DEG  # the axis's top and step (deg)
    steps = (GAMMA_HI_DEG - lo_deg) / GAMMA_STEP_DEG
    if abs(steps - round(steps)) > 1e-9:
        raise InputError(f"{path}: [envelope] gamma_state_min_deg = {lo_deg:g}: expected a whole number of "
                         f"{GAMMA_STEP_DEG:g} deg steps below {GAMMA_HI_DEG:g} deg (the terminal march's gamma axis), "
                         f"e.g. {GAMMA_HI_DEG - GAMMA_STEP_DEG * math.ceil(steps):g} or "
                         f"{GAMMA_HI_DEG - GAMMA_STEP_DEG * math.floor(steps):g}")


def schema_text():
    """Every scenario key as `glideback scenario-keys` prints it: per section, the key, its
    type, default and allowed values, and what it means."""
    lines = []
    for section, keys in SCHEMA.items():
        lines.append(f"[{section}]" if section else "(top level)")
        for key, spec in keys.items():
            if spec.default is None:
                default = "(depends on other keys: the last sentence below)"
            elif spec.kind == "bool":
                default = str(spec.default).lower()
            else:
                default = repr(spec.default) if spec.kind == "str" else str(spec.default)
            if spec.kind in ("float", "int"):
                allowed = f" in [{spec.allowed[0]:g}, {spec.allowed[1]:g}]"
            elif spec.kind.startswith("grid"):
                allowed = f", {spec.kind[4:]} sizes in [{spec.allowed[0]}, {spec.allowed[1]}]"
            elif spec.allowed:
                allowed = f", one of {', '.join(map(repr, spec.allowed))}"
            else:
                allowed = ""
            lines.append(f"  {key} = {default}  ({spec.kind}{allowed})")
            lines.append(f"      {spec.doc}")
        lines.append("")
    return "\n".join(lines)


def _check_value(path, where, key, spec, value):
    label = f"{path}: [{where}] {key}" if where else f"{path}: {key}"
    if spec.kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{label}: expected a number, got {type(value).__name__} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise InputError(f"{label}: expected a finite number, got {value}")
    elif spec.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{label}: expected an integer, got {type(value).__name__} {value!r}")
    elif spec.kind == "bool":
        if not isinstance(value, bool):
            raise InputError(f"{label}: expected true or false, got {value!r}")
    elif spec.kind.startswith("grid"):
        n = int(spec.kind[4:])
        lo, hi = spec.allowed
        if not isinstance(value, list) or any(isinstance(v, bool) or not isinstance(v, int) for v in value):
            raise InputError(f"{label}: expected a list of {n} integers, got {value!r}")
        if value and len(value) != n:
            raise InputError(f"{label}: expected {n} grid sizes (one per axis), got {len(value)}")
        for v in value:
            if not lo <= v <= hi:
                raise InputError(f"{label}: grid size {v} is outside [{lo}, {hi}] points per axis")
        if not value and spec.default:
            raise InputError(f"{label}: expected {n} grid sizes, got an empty list")
        return list(value)
    elif spec.kind == "str":
        if not isinstance(value, str):
            raise InputError(f"{label}: expected a string, got {type(value).__name__} {value!r}")
        if spec.allowed and value not in spec.allowed:
            raise InputError(f"{label}: expected one of {', '.join(map(repr, spec.allowed))}, got {value!r}")
    if spec.kind in ("float", "int"):
        lo, hi = spec.allowed
        if not lo <= value <= hi:
            raise InputError(f"{label}: expected a value in [{lo:g}, {hi:g}], got {value:g}")
    return value


def _unknown_key_message(path, where, key, known):
    label = f"{path}: [{where}] {key}" if where else f"{path}: {key}"
    with_units = [k for k in known if k.startswith(key + "_")]
    if with_units:
        return (f"{label}: the key has no unit; scenario keys carry their unit in the name "
                f"(expected one of {', '.join(with_units)})")
    return f"{label}: unknown key (expected one of {', '.join(sorted(known))})"


def validate(data, path):
    """The scenario dict with every key checked and every default filled in, keyed by
    section ('' for top-level keys). Raises InputError on the first problem."""
    out = {section: {} for section in SCHEMA}
    for key, value in data.items():
        if isinstance(value, dict):
            if key not in SCHEMA or key == "":
                raise InputError(f"{path}: [{key}]: unknown section (expected one of "
                                 f"{', '.join(s for s in SCHEMA if s)})")
            section = SCHEMA[key]
            for sub, subvalue in value.items():
                if sub not in section:
                    raise InputError(_unknown_key_message(path, key, sub, section))
                out[key][sub] = _check_value(path, key, sub, section[sub], subvalue)
        else:
            if key not in SCHEMA[""]:
                raise InputError(_unknown_key_message(path, "", key, SCHEMA[""]))
            out[""][key] = _check_value(path, "", key, SCHEMA[""][key], value)
    for section, keys in SCHEMA.items():
        for key, spec in keys.items():
            out[section].setdefault(key, spec.default)
    _fill_dependent_defaults(out)
    return out


def _ordered(path, section, lo_key, hi_key, values):
    if not values[section][lo_key] < values[section][hi_key]:
        raise InputError(f"{path}: [{section}] {lo_key} = {values[section][lo_key]:g} must be "
                         f"below {hi_key} = {values[section][hi_key]:g}")


def check_initial_box(scenario):
    """InputError unless the scenario's initial-state box lies inside its flight domain: a
    start outside it would end as a failure ("leaving the flight domain") at its first
    check. Checked where runs are flown (testbed.flyrun.setup, before any output), not on
    load: a scenario that only computes an envelope never draws a start."""
    path, values = scenario.source, scenario.raw
    i, d = values["initial"], values["flight_domain"]
    y_limit = d["max_abs_y_ft"]
    checks = (("min_altitude_ft", i["min_altitude_ft"] >= d["min_altitude_ft"], "min_altitude_ft", "at or above"),
              ("max_altitude_ft", i["max_altitude_ft"] <= d["max_altitude_ft"], "max_altitude_ft", "at or below"),
              ("min_x_ft", i["min_x_ft"] >= d["min_x_ft"], "min_x_ft", "at or above"),
              ("max_x_ft", i["max_x_ft"] <= d["max_x_ft"], "max_x_ft", "at or below"),
              ("min_y_ft", i["min_y_ft"] >= -y_limit, "max_abs_y_ft", "at or above minus"),
              ("max_y_ft", i["max_y_ft"] <= y_limit, "max_abs_y_ft", "at or below"),
              ("min_speed_kt", i["min_speed_kt"] >= d["min_speed_kt"], "min_speed_kt", "at or above"),
              ("max_speed_kt", i["max_speed_kt"] <= d["max_speed_kt"], "max_speed_kt", "at or below"),
              ("min_gamma_deg", i["min_gamma_deg"] >= d["min_gamma_deg"], "min_gamma_deg", "at or above"),
              ("max_gamma_deg", i["max_gamma_deg"] <= d["max_gamma_deg"], "max_gamma_deg", "at or below"))
    for key, ok, limit_key, relation in checks:
        if not ok:
            raise InputError(f"{path}: [initial] {key} = {i[key]:g}: expected {relation} [flight_domain] "
                             f"{limit_key} = {d[limit_key]:g} (every start must lie inside the flight domain)")


def _resolve_vehicle(path, folder):
    candidates = [Path(folder)] if Path(folder).is_absolute() else [path.parent / folder, PROJECT_ROOT / folder]
    for c in candidates:
        xml = c / "rlv.xml"
        if xml.is_file():
            return xml.resolve()
    raise InputError(f"{path}: [vehicle] folder: no rlv.xml in {folder!r} (looked in "
                     f"{', '.join(str(c) for c in candidates)})")


def _resolve_wind(path, profile):
    if profile == "default":
        return "default"
    csv = path.parent / profile
    if not csv.is_file():
        raise InputError(f"{path}: [wind] profile: wind file {str(csv)!r} not found "
                         "(expected 'default' or a CSV path relative to the scenario file)")
    return str(csv.resolve())


TLS_KEYS = ("tls_ca_file", "tls_cert_file", "tls_key_file")


def _resolve_tls(path, cluster):
    """{[cluster] key: absolute path} of the TLS files the scenario names (only the keys
    given); InputError for a missing file, or a key file or a CA without its certificate."""
    files = {}
    for key in TLS_KEYS:
        if not cluster[key]:
            continue
        f = Path(cluster[key]) if Path(cluster[key]).is_absolute() else path.parent / cluster[key]
        if not f.is_file():
            raise InputError(f"{path}: [cluster] {key}: file {str(f)!r} not found (expected a PEM file, "
                             "absolute or relative to the scenario file)")
        files[key] = str(f.resolve())
    missing = [k for k in ("tls_ca_file", "tls_cert_file") if k not in files]
    if files and missing:
        raise InputError(f"{path}: [cluster] {' and '.join(missing)}: missing (a TLS client needs the "
                         "authority's certificate tls_ca_file and its own certificate tls_cert_file, given "
                         f"together with {', '.join(sorted(files))})")
    return files


_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,99}")


def _check_name(path, name, from_file_name):
    """The scenario name names the default output folder runs/<name>: it must be one plain
    folder name (no separators, no '..', not absolute), so that nothing a scenario says
    can write outside the output folder."""
    if not _NAME.fullmatch(name) or ".." in name:
        where = (f"the file name {path.name!r} gives the name {name!r}; set `name`" if from_file_name
                 else f"name = {name!r}")
        raise InputError(f"{path}: {where}: expected a plain folder name of letters, digits, '.', '_', '+' "
                         "and '-' (starting with a letter or digit, at most 100 characters, no '..'), "
                         "since it names the output folder runs/<name>")
    return name


def load(path):
    """Read and validate a scenario file; returns a Scenario in internal units."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: scenario file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read the scenario file: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    v = validate(data, path)
    for section, lo, hi in [("flight_domain", "min_speed_kt", "max_speed_kt"),
                            ("flight_domain", "min_gamma_deg", "max_gamma_deg"),
                            ("controls", "min_alpha_deg", "max_alpha_deg"),
                            ("touchdown", "min_speed_kt", "max_speed_kt"),
                            ("guidance", "pilot_min_hold_s", "pilot_max_hold_s")] + [
                            ("initial", f"min_{q}", f"max_{q}") for q in ("altitude_ft", "x_ft", "y_ft", "speed_kt",
                                                                           "gamma_deg", "heading_deg")]:
        _ordered(path, section, lo, hi, v)
    ratio = v["sim"]["rate_hz"] / v["guidance"]["rate_hz"]
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise InputError(f"{path}: [guidance] rate_hz = {v['guidance']['rate_hz']:g}: expected a divisor of "
                         f"[sim] rate_hz = {v['sim']['rate_hz']:g}")
    if v["controller"]["compare_without"] and not v["controller"]["enabled"]:
        raise InputError(f"{path}: [controller] compare_without = true: the comparison flies every run again with "
                         "the controller off; expected enabled = true (with enabled = false the runs are already "
                         "flown without it)")
    e = v["envelope"]
    if e["slow_speed_axis"] and e["formulation"] != "reach-avoid":
        raise InputError(f"{path}: [envelope] slow_speed_axis = true: the energy-aware slow problem is a "
                         f"reach-avoid march; expected false with formulation {e['formulation']!r} "
                         "(its default there)")
    _check_gamma_axis(path, e["gamma_state_min_deg"])
    if e["gamma_state_below_ft"] > 0.0 and not (e["slow_speed_axis"] and e["formulation"] == "reach-avoid"):
        raise InputError(f"{path}: [envelope] gamma_state_below_ft = {e['gamma_state_below_ft']:g}: the terminal "
                         "march extends the energy-aware slow problem; expected slow_speed_axis = true and "
                         "formulation 'reach-avoid', or gamma_state_below_ft = 0")
    d, t, c = v["flight_domain"], v["touchdown"], v["cones"]
    # the aimed touchdown set's margins (envelope.aim): reach-avoid only, and less than the limit
    for key, what, limit, limit_text in (
            ("long_margin_ft", "touchdown box", 2.0 * t["half_length_ft"],
             f"the touchdown box's length, 2 x [touchdown] half_length_ft = {2.0 * t['half_length_ft']:g} ft"),
            ("heading_margin_deg", "heading limit", t["max_heading_deg"],
             f"[touchdown] max_heading_deg = {t['max_heading_deg']:g}")):
        if e[key] > 0.0 and e["formulation"] != "reach-avoid":
            raise InputError(f"{path}: [envelope] {key} = {e[key]:g}: the paper formulation keeps the paper's "
                             f"{what}; expected 0 with formulation 'paper' (its default there)")
        if not e[key] < limit:
            raise InputError(f"{path}: [envelope] {key} = {e[key]:g}: expected less than {limit_text}")
    if not (d["min_speed_kt"] <= t["min_speed_kt"] and t["max_speed_kt"] <= d["max_speed_kt"]):
        raise InputError(f"{path}: [touchdown] speeds {t['min_speed_kt']:g}..{t['max_speed_kt']:g} kt must lie "
                         f"inside [flight_domain] {d['min_speed_kt']:g}..{d['max_speed_kt']:g} kt")
    domain = FlightDomain(
        max_altitude_ft=d["max_altitude_ft"], min_x_ft=d["min_x_ft"], max_x_ft=d["max_x_ft"],
        max_abs_y_ft=d["max_abs_y_ft"], min_speed_fps=d["min_speed_kt"] * FPS_PER_KT,
        max_speed_fps=d["max_speed_kt"] * FPS_PER_KT, min_gamma_rad=d["min_gamma_deg"] * RAD_PER_DEG,
        max_gamma_rad=d["max_gamma_deg"] * RAD_PER_DEG,
        min_alpha_rad=v["controls"]["min_alpha_deg"] * RAD_PER_DEG,
        max_alpha_rad=v["controls"]["max_alpha_deg"] * RAD_PER_DEG,
        max_bank_rad=v["controls"]["max_bank_deg"] * RAD_PER_DEG)
    touchdown = TouchdownLimits(
        max_sink_fps=t["max_sink_fps"], min_speed_fps=t["min_speed_kt"] * FPS_PER_KT,
        max_speed_fps=t["max_speed_kt"] * FPS_PER_KT, x_half_ft=t["half_length_ft"],
        y_half_ft=t["half_width_ft"], psi_half_rad=t["max_heading_deg"] * RAD_PER_DEG)
    cones = Cones(sink_s=c["sink_s"], speed_ft_per_fps=c["speed_ft_per_kt"] / FPS_PER_KT,
                  x_ft_per_ft=c["x_ft_per_ft"], y_ft_per_ft=c["y_ft_per_ft"],
                  heading_rad_per_ft=c["heading_deg_per_ft"] * RAD_PER_DEG)
    r = v["runway"]
    wind_profile = _resolve_wind(path, v["wind"]["profile"])
    return Scenario(
        name=_check_name(path, v[""]["name"] or path.stem, not v[""]["name"]), source=path.resolve(),
        text=text,
        vehicle_xml=_resolve_vehicle(path, v["vehicle"]["folder"]),
        runway=Runway(r["latitude_deg"], r["longitude_deg"], r["elevation_ft"], r["heading_deg"]),
        wind_profile=wind_profile, wind=load_profile(None if wind_profile == "default" else wind_profile),
        wind_bound_sigmas=v["wind"]["bound_sigmas"], domain=domain, touchdown=touchdown,
        cones=cones, envelope=dict(v["envelope"]), raw=v, tls_files=_resolve_tls(path, v["cluster"]))
