"""Configuration schema of a Maglev Lab run: one validated tree for the CLI, the API and the live lab.

A configuration is a preset (a TOML file in ``maglev/presets/`` or any file a user writes) plus
overrides given by dotted path, e.g. ``{"sampling.f0": 4000, "limits.v_max": 100}``. Every field
carries its SI unit and its allowed range; a bad value raises :class:`ConfigError` with one line
per problem that names the field and what it accepts.

Design numbers are never stored here: where a gain field is ``None`` the design functions compute it
from the specification fields beside it (settling time, bandwidth, overshoot, pole positions).
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from maglev.errors import ConfigError  # its home is maglev.errors (maglev.law raises it too); users import it here
from maglev.law import check as check_law

PRESET_DIR = Path(__file__).parent / "presets"


class Section(BaseModel):
    """Base of every section: unknown keys and non-finite numbers are errors."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True, frozen=False)


def _f(default, *, unit: str, desc: str, **bounds):
    return Field(default, description=f"{desc} [{unit}]", **bounds)


# --------------------------------------------------------------------------------------------
# Plants
# --------------------------------------------------------------------------------------------
class PabstPlantConfig(Section):
    """Pabst (2018), Table 1: sphere under an electromagnet, eqs. 57-59."""

    model: Literal["pabst"] = "pabst"
    R: float = _f(5.0e-1, unit="ohm", desc="coil resistance", gt=0, le=1e3)
    L1: float = _f(6.0725e-2, unit="H", desc="coil inductance with the sphere removed", gt=0, le=10)
    k: float = _f(1.5236e-6, unit="N m^2/A^2", desc="magnetic force constant k = L0 x0 / 2", gt=0, le=1)
    mass: float = _f(1.0448e-3, unit="kg", desc="sphere mass", gt=0, le=10)
    D: float = _f(6.340e-3, unit="m", desc="sphere diameter", gt=0, le=0.2)
    g: float = _f(9.810, unit="m/s^2", desc="gravitational acceleration", gt=0, le=100)
    rho: float = _f(1.2928, unit="kg/m^3", desc="fluid (air) density", ge=0, le=2e4)
    eta: float = _f(1.720e-5, unit="N s/m^2", desc="fluid (air) dynamic viscosity", ge=0, le=10)
    drag: Literal["morrison", "stokes", "none"] = Field("morrison", description="drag model (eqs. 25-29)")
    buoyancy: bool = Field(True, description="include the buoyancy force f_e")
    x_max: float = _f(0.08, unit="m", desc="lower travel limit: below it the sphere is out of range (floor)", gt=0, le=1)

    @model_validator(mode="after")
    def _travel(self):
        if self.drag == "morrison" and self.eta == 0:
            raise ValueError("plant.eta must be > 0 for the Morrison drag model (Re = rho |c| D / eta); use plant.drag = 'none'")
        if self.x_max <= self.D / 2:
            raise ValueError(f"plant.x_max must be > D/2 = {self.D / 2:g} m (got {self.x_max:g})")
        return self


class SpechtPlantConfig(Section):
    """Specht (2025): the nonlinear plant whose linearization is the printed (A, B, C).

    The fields are the printed linear-model entries; the nonlinear parameters are derived from them
    (see :mod:`maglev.specht`).
    """

    model: Literal["specht"] = "specht"
    a_x: float = _f(244.75, unit="1/s^2", desc="A[2,0]: d(accel)/d(position) at the operating point", gt=0, le=1e6)
    a_i: float = _f(13.9929, unit="m/(A s^2)", desc="-A[2,1]: -d(accel)/d(current) at the operating point", gt=0, le=1e6)
    r_over_l: float = _f(7.5, unit="1/s", desc="-A[1,1] = R/L", gt=0, le=1e6)
    inv_l: float = _f(2.5, unit="1/H", desc="B[1] = 1/L", gt=0, le=1e6)
    g: float = _f(9.81, unit="m/s^2", desc="gravitational acceleration", gt=0, le=100)
    mass: float = _f(0.05, unit="kg", desc="true ball mass (live parameter; the controller keeps the printed model)", gt=0, le=10)
    model_mass: float = _f(0.05, unit="kg", desc="mass for which the printed entries hold: fixes the magnet constant k", gt=0, le=10)
    x_min: float = _f(0.01, unit="m", desc="closest approach to the magnet face (contact), absolute; > 0 (force ~ 1/x^2)", gt=0, le=1)
    x_max: float = _f(0.2, unit="m", desc="lower travel limit, absolute", gt=0, le=10)


class EliasPlantConfig(Section):
    """Elias et al. (2016), eq. 7: m y'' = -k y' + m g - lambda mu i^2 / (2 (1 + mu y)^2) + w(t)."""

    model: Literal["elias"] = "elias"
    mass: float = _f(0.035, unit="kg", desc="ball mass (uncertain in [0.0226, 0.05] in the paper)", gt=0, le=10)
    g: float = _f(9.8, unit="m/s^2", desc="gravitational acceleration", gt=0, le=100)
    friction: float = _f(0.001, unit="N s/m", desc="viscous friction coefficient k", ge=0, le=100)
    lam: float = _f(0.46, unit="H", desc="lambda", gt=0, le=100)
    mu: float = _f(2.0, unit="1/m", desc="mu", gt=0, le=1e4)
    y0: float = _f(0.04, unit="m", desc="operating point y0", gt=0, le=10)
    y_min: float = _f(0.0, unit="m", desc="contact position (magnet face)", ge=0, le=10)
    y_max: float = _f(0.2, unit="m", desc="lower travel limit", gt=0, le=10)


PlantConfig = Annotated[Union[PabstPlantConfig, SpechtPlantConfig, EliasPlantConfig], Field(discriminator="model")]


# --------------------------------------------------------------------------------------------
# Common sections
# --------------------------------------------------------------------------------------------
class InitialConfig(Section):
    x: float = _f(0.02, unit="m", desc="initial sphere position (distance below the coil face plane); \"reference\":"
                  " the reference's value at t = 0", ge=0, le=10)
    at_reference: bool = Field(False, description="start at the reference's value at t = 0 (what initial.x ="
                               " \"reference\" sets): a run without the start-up transient of a sphere placed"
                               " elsewhere; initial.x then holds that value")

    @model_validator(mode="before")
    @classmethod
    def _x_reference(cls, data):
        if isinstance(data, dict) and isinstance(data.get("x"), str) and data["x"].strip().lower() == "reference":
            data = {**data, "at_reference": True}
            data.pop("x")
        return data
    c: float = _f(0.0, unit="m/s", desc="initial sphere velocity (positive downwards)", ge=-100, le=100)
    i: float = _f(0.0, unit="A", desc="initial coil current", ge=-1e3, le=1e3)
    filters: Literal["steady", "zero"] = Field(
        "steady", description="start of the controller's filters (cascade): steady = the reference prefilter at rest"
        " at r(0), the x filter at x(0), the anti-aliasing filter at i(0); zero = every filter and controller"
        " state at 0, as Pabst (2018, section 3) starts its simulations (only the plant keeps x, c, i)")


class SamplingConfig(Section):
    f0: float = _f(2000.0, unit="Hz", desc="sampling frequency of the digital controllers", gt=0, le=1e6)

    @property
    def T0(self) -> float:
        """The sampling period T0 = 1/f0 [s]: its one home (every design and kernel reads it here)."""
        return 1.0 / self.f0


class IntegrationConfig(Section):
    method: Literal["euler", "rk4"] = Field("euler", description="fixed-step integrator (the thesis uses Euler)")
    dt: float = _f(1.0e-5, unit="s", desc="integration step", gt=0, le=1e-2)


class LimitsConfig(Section):
    v_max: float = _f(50.0, unit="V", desc="coil voltage saturation: v in [-v_max, v_max]", gt=0, le=1e4)
    i_diverge: float = _f(1.0e3, unit="A", desc="a current beyond this is reported as a diverged run", gt=0, le=1e6)


class ReferenceConfig(Section):
    kind: Literal["constant", "step", "square", "triangle", "sine", "staircase"] = Field(
        "sine", description="reference profile (staircase: the cascade's static-law experiment, see stairs)")
    mean: float = _f(0.02, unit="m (A for the current loop alone)", desc="mean value", ge=-1e3, le=1e3)
    amplitude: float = _f(0.005, unit="m (A for the current loop alone)", desc="amplitude (step: size of the step)", ge=-1e3, le=1e3)
    frequency: float = _f(2.0, unit="Hz", desc="frequency of square, triangle and sine", gt=0, le=1e4)
    step_time: float = _f(0.0, unit="s", desc="time of the step", ge=0, le=1e6)
    prefilter: Literal["auto", "none", "first_order", "hz"] = Field(
        "auto", description="prefilter in front of the loop: auto = the thesis's choice for the outer controller")
    prefilter_tau: float | None = _f(None, unit="s", desc="first-order prefilter time constant (None: from the design)", gt=0, le=100)
    stairs: int = Field(5, ge=1, le=1000, description="staircase: mean until step_time, then one stair of amplitude"
                        " every 1/frequency s, stairs of them, the last held [1]")


class DisturbanceConfig(Section):
    pulse_force: float = _f(0.0, unit="N", desc="force pulse on the sphere (positive downwards)", ge=-100, le=100)
    pulse_start: float = _f(0.0, unit="s", desc="start of the force pulse", ge=0, le=1e6)
    pulse_duration: float = _f(0.0, unit="s", desc="length of the force pulse", ge=0, le=1e3)
    vibration_amplitude: float = _f(0.0, unit="N", desc="base-vibration force amplitude w(t)", ge=0, le=100)
    vibration_frequency: float = _f(5.0, unit="Hz", desc="base-vibration frequency", gt=0, le=1e4)
    vibration_start: float = _f(0.0, unit="s", desc="base vibration acts from this time on", ge=0, le=1e6)
    mass_factor: float = _f(1.0, unit="1", desc="true mass / design mass (the controller keeps the design mass)", gt=0, le=100)
    noise_x: float = _f(0.0, unit="m", desc="sensor noise (standard deviation) on sampled position", ge=0, le=1)
    noise_i: float = _f(0.0, unit="A", desc="sensor noise (standard deviation) on sampled current", ge=0, le=100)
    seed: int = Field(0, ge=0, le=2**62, description="seed of the noise generators")
    tone_x: float = _f(0.0, unit="m", desc="sensor tone: amplitude of a sinusoid picked up by the position"
                       " measurement before its analog filter (cascade; 0: none)", ge=0, le=0.1)
    tone_i: float = _f(0.0, unit="A", desc="sensor tone: amplitude of a sinusoid picked up by the current"
                       " measurement before the anti-aliasing filter H_f, eq. 75 (cascade; 0: none)", ge=0, le=100)
    tone_frequency: float = _f(1900.0, unit="Hz", desc="frequency of the sensor tone", gt=0, le=1e5)
    tone_start: float = _f(0.0, unit="s", desc="the sensor tone acts from this time on", ge=0, le=1e6)

    def has_tone(self) -> bool:
        return self.tone_x > 0.0 or self.tone_i > 0.0


class ExcitationConfig(Section):
    """Test signals for identification (cascade; off by default): computed at each controller sample, held
    (ZOH) until the next, added to the coil voltage (before its +-v_max clip), to i_ref or to the position
    reference. ``held``: the sphere is held at ``held_x`` (x fixed, c = 0, only eq. 59 evolves) and the coil
    voltage is the excitation alone (the controller's output is not applied): R and L from a voltage step."""

    kind: Literal["off", "prbs", "multisine", "chirp", "step"] = Field(
        "off", description="test signal: prbs = +-amplitude from a maximum-length shift register; multisine ="
        " n_sines log-spaced sines in [f_min, f_max] (Schroeder phases), peak <= amplitude; chirp = a linear sweep"
        " f_min -> f_max in sweep_time, repeated; step = amplitude from start on")
    target: Literal["v", "i_ref", "reference"] = Field(
        "v", description="where it is added: v = the coil voltage [V], i_ref = the current reference [A],"
        " reference = the position reference x_ref [m] (the current loop alone: its current reference [A])")
    amplitude: float = _f(1.0, unit="V, A or m (by target)", desc="amplitude of the test signal", ge=-1e3, le=1e3)
    start: float = _f(0.0, unit="s", desc="the test signal acts from this time on (0 before)", ge=0, le=1e6)
    prbs_order: int = Field(10, ge=2, le=20, description="prbs: length n of the shift register; the sequence"
                            " repeats every 2^n - 1 bits [1]")
    prbs_bit_samples: int = Field(1, ge=1, le=100000, description="prbs: bit period in controller samples"
                                  " (a bit lasts prbs_bit_samples / sampling.f0 s) [1]")
    seed: int = Field(1, ge=0, le=2**62, description="prbs: seed of the register's initial state [1]")
    f_min: float = _f(1.0, unit="Hz", desc="multisine: lowest frequency; chirp: start frequency", gt=0, le=1e5)
    f_max: float = _f(100.0, unit="Hz", desc="multisine: highest frequency; chirp: end frequency", gt=0, le=1e5)
    n_sines: int = Field(10, ge=1, le=32, description="multisine: number of sines [1]")
    sweep_time: float = _f(1.0, unit="s", desc="chirp: length of one sweep f_min -> f_max", gt=0, le=1e5)
    held: bool = Field(False, description="held sphere: x fixed at held_x, the coil voltage is the excitation alone")
    held_x: float = _f(0.02, unit="m", desc="held sphere: the gap x at which the sphere is held", gt=0, le=1)

    def is_off(self) -> bool:
        return self.kind == "off" and not self.held


class OutputConfig(Section):
    sample_rate: float = _f(10000.0, unit="Hz", desc="rate at which signals are recorded", gt=0, le=1e7)


class MetricsConfig(Section):
    t_start: float = _f(0.0, unit="s", desc="signal powers (eq. 80) are averaged from this time to the end", ge=0, le=1e6)


# --------------------------------------------------------------------------------------------
# Cascade (Pabst 2018, section 3.2)
# --------------------------------------------------------------------------------------------
class InnerConfig(Section):
    """Inner current loop: PID designed on G_vi(s) H_f(s) at x_e (section 3.2.1)."""

    discretization: Literal[1, 2, 3] = Field(2, description="1: eq. 41 (position); 2: eqs. 42-45 (velocity); 3: eqs. 47-53 (Z transform, lagged D)")
    settling_time: float = _f(10.0e-3, unit="s", desc="specified settling time t_a = 4/(zeta w_n)", gt=0, le=10)
    bandwidth_hz: float = _f(100.0, unit="Hz", desc="specified closed-loop bandwidth f_b", gt=0, le=1e5)
    design_x: float | None = _f(None, unit="m", desc="equilibrium x_e of the design (None: D/2, the most sensitive point)", gt=0, le=1)
    kp: float | None = _f(None, unit="V/A", desc="override of the designed K_p", ge=-1e7, le=1e7)
    ti: float | None = _f(None, unit="s", desc="override of the designed T_i", gt=0, le=1e3)
    td: float | None = _f(None, unit="s", desc="override of the designed T_d", ge=0, le=1e3)
    t1_ratio: float = _f(0.1, unit="1", desc="T_1 / T_d of the lagged derivative (eq. 46)", gt=0, le=10)
    anti_aliasing: bool = Field(True, description="first-order anti-aliasing filter on the current (eq. 75)")
    tau_f: float | None = _f(None, unit="s", desc="anti-aliasing time constant (None: 1/w_b)", gt=0, le=10)
    anti_windup: bool = Field(True, description="anti-windup of the PID under the +-v_max limit: Discretizations 2-3 keep"
                              " the saturated v in their recursion, 1 stops its sum while v is clipped; false: the"
                              " textbook without protection, the sum winds up")
    literal_eq41: bool = Field(False, description="Discretization 1 as eq. 41 is printed: the integral without its running sum")
    literal_eq53: bool = Field(False, description="Discretization 3 with gamma from T_i, as eq. 53 is printed (instead of T_1)")
    open_loop_x_e: float | None = _f(None, unit="m", desc="open loop (Figure 11): hold the equilibrium voltage R i_e(x_e) of"
                                     " this position, start at i_e(x_e), no current control", gt=0, le=1)


class OuterConfig(Section):
    """Outer position loop on the feedback-linearized plant 1/s^2 (section 3.2.2)."""

    kind: Literal["pid", "pd", "none"] = Field("pid", description="outer controller; none = the current loop alone (x driven)")
    settling_time: float = _f(0.1, unit="s", desc="specified settling time (PID: all three poles at -4/t_a real part)", gt=0, le=100)
    overshoot: float = _f(0.03, unit="1", desc="specified step overshoot of the PD design (fraction)", gt=0, lt=1)
    kp: float | None = _f(None, unit="1/s^2", desc="override of the designed K_p (eq. 39 form)", ge=-1e9, le=1e9)
    ti: float | None = _f(None, unit="s", desc="override of the designed T_i", gt=0, le=1e3)
    td: float | None = _f(None, unit="s", desc="override of the designed T_d", ge=0, le=1e3)
    x_filter: bool = Field(True, description="first-order low-pass on x before sampling (section 3.2.2)")
    tau_x: float | None = _f(None, unit="s", desc="x filter time constant (None: 1/w_b of the closed outer loop)", gt=0, le=10)
    gravity_feedforward: bool = Field(False, description="add u = -(g - f_e/m) to the PD output (not in the thesis)")


class CompensatorConfig(Section):
    """Feedback linearization i_ref = x sqrt(-m u / k) (eq. 36) with the controller's own model values."""

    mass: float | None = _f(None, unit="kg", desc="mass the compensator assumes (None: plant.mass)", gt=0, le=10)
    k: float | None = _f(None, unit="N m^2/A^2", desc="force constant the compensator assumes (None: plant.k)", gt=0, le=1)


class DriveConfig(Section):
    """How x moves when the outer loop is off (Figure 16): a Gaussian random position."""

    mode: Literal["random", "mechanics"] = Field("random", description="random: x is driven; mechanics: x follows eqs. 57-58")
    mean: float | None = _f(None, unit="m", desc="mean of x (None: D)", gt=0, le=1)
    std: float | None = _f(None, unit="m", desc="standard deviation of x (None: D/2)", ge=0, le=1)
    rate: float = _f(2000.0, unit="Hz", desc="rate of new random positions (x is linear in between)", gt=0, le=1e6)


# --------------------------------------------------------------------------------------------
# State feedback (Specht 2025) and TS fuzzy (Elias et al. 2016): filled in by their modules
# --------------------------------------------------------------------------------------------
class StateFeedbackConfig(Section):
    settling_time: float = _f(0.5, unit="s", desc="specified settling time t_a: poles at -(2n+2)/t_a", gt=0, le=100)
    poles: list[float] | None = Field(None, description="explicit closed-loop poles [1/s] (None: from settling_time)")
    k: list[float] | None = Field(None, description="override of the designed gain K (state order of the model)")
    alpha: float | None = Field(None, description="override of the reference gain alpha")
    design: Literal["place", "lqr"] = Field("place", description="pole placement or LQR")
    lqr_q: list[float] = Field([1.0, 1.0, 1.0], description="LQR state weights (diagonal)")
    lqr_r: float = Field(1.0, gt=0, description="LQR input weight")
    relative: bool = Field(True, description="reference and initial.x are deviations from the operating point "
                                             "(the source's coordinates); False: absolute positions")


class ObserverConfig(Section):
    enabled: bool = Field(False, description="feed back the Luenberger estimate instead of the true state")
    time_factor: float = _f(0.5, unit="1", desc="t_obs = time_factor * t_a", gt=0, le=100)
    poles: list[float] | None = Field(None, description="explicit observer poles [1/s]")
    initial: Literal["plant", "zero"] = Field("plant", description="x_hat(0) = x(0) (scenario 1) or 0 (scenario 2)")


class FuzzyConfig(Section):
    theorem: Literal["2.1", "2.2"] = Field("2.2", description="LMI design theorem")
    gamma: float = _f(0.7071, unit="1", desc="attenuation level", gt=0, le=1e6)
    beta: float = _f(200.0, unit="1", desc="gain bound (Theorem 2.2)", gt=0, le=1e9)
    sigma: float = _f(0.2, unit="1", desc="X > sigma I (Theorem 2.2)", gt=0, le=1e6)
    mass_min: float = _f(0.0226, unit="kg", desc="lower end of the mass range", gt=0, le=10)
    mass_max: float = _f(0.05, unit="kg", desc="upper end of the mass range", gt=0, le=10)
    y_lo: float = _f(0.0, unit="m", desc="upper end (magnet side) of the position range y of the sector nonlinearity", ge=0, le=10)
    y_hi: float = _f(0.15, unit="m", desc="lower end of the position range y of the sector nonlinearity", gt=0, le=10)
    output: Literal["position", "state"] = Field("position", description="performance output y = C x: C = [1 0] or I")
    gains: Literal["designed", "printed"] = Field("designed", description="our LMI gains or the paper's Table 1")
    offset_w: bool = Field(True, description="i0^2 of eq. 10 contains the base force w(t) (the paper's model); "
                                             "False: the controller does not know w")
    offset_mass: float | None = _f(None, unit="kg", desc="mass in i0^2 of eq. 9 (None: the true plant mass; the Elias preset: the nominal 35 g)", gt=0, le=10)
    i_max: float = _f(5.0, unit="A", desc="coil current limit: i^2 = u + i0^2 is clamped to [0, i_max^2]", gt=0, le=1e3)
    relative: bool = Field(True, description="initial.x is the deviation x1 = y - y0 (the source's coordinates); False: absolute y")

    @model_validator(mode="after")
    def _ranges(self):
        if not self.y_hi > self.y_lo:
            raise ValueError(f"fuzzy.y_hi must be > fuzzy.y_lo (got [{self.y_lo:g}, {self.y_hi:g}] m)")
        return self


class DigitalConfig(Section):
    """Effects of the digital implementation on the cascade's controller (built-in or a law): all off by default."""

    adc_bits: int = Field(0, ge=0, le=24, description="ADC resolution of the sampled x and i [bits] (0: ideal)")
    x_range: float = _f(0.08, unit="m", desc="ADC input range of x: [0, x_range]", gt=0, le=1)
    i_range: float = _f(5.0, unit="A", desc="ADC input range of i: [-i_range, i_range]", gt=0, le=1e3)
    dac_bits: int = Field(0, ge=0, le=24, description="resolution of the voltage output over [-v_max, v_max] [bits] (0: ideal)")
    delay: bool = Field(False, description="one sample of computation delay: the v computed at n T0 acts from (n+1) T0")
    jitter: float = _f(0.0, unit="1", desc="sampling jitter: standard deviation of each sampling instant, a fraction"
                       " of T0 (seeded by disturbance.seed; kept within +-T0/2)", ge=0, le=0.25)

    def is_ideal(self) -> bool:
        return self.adc_bits == 0 and self.dac_bits == 0 and not self.delay and self.jitter == 0.0


class LawConfig(Section):
    """The student's own digital controller, in the control-law language of :mod:`maglev.law`."""

    source: str = Field("", max_length=10_000, description="the law, run every sample (empty: the built-in controller)")
    output: Literal["v", "u"] = Field("v", description="v: the law is the whole controller and sets the coil voltage;"
                                                       " u: the outer law only, sets the acceleration u (eq. 36 and the"
                                                       " inner PID kept)")


ARCHITECTURES = ("cascade", "state_feedback", "ts_fuzzy")
MAX_DURATION = 3600  #: [s] the longest run: a preset's ``duration``, ``simulate(duration=)``, ``--duration``


def check_duration(duration: float, name: str = "duration") -> float:
    """A run's length, finite and in (0, :data:`MAX_DURATION`] s; else a :class:`ConfigError` naming ``name``."""
    if not (math.isfinite(duration) and 0 < duration <= MAX_DURATION):
        raise ConfigError([f"{name}: must be a number in (0, {MAX_DURATION}] s (got {duration!r})"])
    return duration


class Config(Section):
    """One run: plant, digital controller, reference, disturbances, integration and output."""

    @property
    def current_loop_only(self) -> bool:
        """The cascade without its outer loop (``outer.kind = "none"``): the current loop alone, tracking a
        current reference; no position reference to follow."""
        return self.architecture == "cascade" and self.outer.kind == "none"

    name: str = Field("custom", max_length=80)
    title: str = Field("", max_length=200)
    title_pt: str = Field("", max_length=200, description="the title in pt-BR (the landing page's Portuguese)")
    description: str = Field("", max_length=4000)
    source: str = Field("", max_length=200, description="source document and section")
    source_pt: str = Field("", max_length=200, description="the source and section in pt-BR (the landing page's Portuguese)")
    architecture: Literal["cascade", "state_feedback", "ts_fuzzy"] = "cascade"
    duration: float = _f(1.0, unit="s", desc="default length of a batch run", gt=0, le=MAX_DURATION)

    plant: PlantConfig = Field(default_factory=PabstPlantConfig)
    initial: InitialConfig = Field(default_factory=InitialConfig)
    sampling: SamplingConfig = Field(default_factory=SamplingConfig)
    integration: IntegrationConfig = Field(default_factory=IntegrationConfig)
    limits: LimitsConfig = Field(default_factory=LimitsConfig)
    reference: ReferenceConfig = Field(default_factory=ReferenceConfig)
    disturbance: DisturbanceConfig = Field(default_factory=DisturbanceConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)
    metrics: MetricsConfig = Field(default_factory=MetricsConfig)

    inner: InnerConfig = Field(default_factory=InnerConfig)
    outer: OuterConfig = Field(default_factory=OuterConfig)
    compensator: CompensatorConfig = Field(default_factory=CompensatorConfig)
    drive: DriveConfig = Field(default_factory=DriveConfig)

    state_feedback: StateFeedbackConfig = Field(default_factory=StateFeedbackConfig)
    observer: ObserverConfig = Field(default_factory=ObserverConfig)
    fuzzy: FuzzyConfig = Field(default_factory=FuzzyConfig)
    law: LawConfig = Field(default_factory=LawConfig)
    digital: DigitalConfig = Field(default_factory=DigitalConfig)
    excitation: ExcitationConfig = Field(default_factory=ExcitationConfig)

    @model_validator(mode="after")
    def _consistent(self):
        T0 = self.sampling.T0
        if self.integration.dt > T0 * (1 + 1e-9):
            raise ValueError(
                f"integration.dt = {self.integration.dt:g} s is longer than the sampling period 1/sampling.f0 = {T0:g} s;"
                " allowed: dt <= 1/f0")
        if self.output.sample_rate * self.integration.dt > 1 + 1e-9:
            raise ValueError(
                f"output.sample_rate = {self.output.sample_rate:g} Hz is faster than the integration step allows;"
                f" allowed: <= 1/integration.dt = {1 / self.integration.dt:g} Hz")
        n_steps = self.duration / self.integration.dt
        if n_steps > 5e8:
            raise ValueError(f"duration / integration.dt = {n_steps:.3g} steps; allowed: at most 5e8")
        expected = {"cascade": "pabst", "state_feedback": "specht", "ts_fuzzy": "elias"}[self.architecture]
        if self.plant.model != expected:
            raise ValueError(f"architecture '{self.architecture}' needs plant.model = '{expected}' (got '{self.plant.model}')")
        if self.initial.at_reference:  # initial.x = "reference": the reference's value at t = 0, in its coordinates
            x0 = reference_at_start(self)
            if self.initial.x != x0:
                self.initial.x = x0
        if self.architecture == "cascade" and self.initial.x < self.plant.D / 2:
            raise ValueError(f"initial.x = {self.initial.x:g} m is inside the coil; allowed: >= D/2 = {self.plant.D / 2:g} m")
        if self.initial.filters == "zero" and self.architecture != "cascade":
            raise ValueError(f"initial.filters = 'zero' sets the cascade's prefilter and x filter; the {self.architecture}"
                             " architecture has neither; allowed: 'steady'")
        if self.architecture != "cascade" and not self.digital.is_ideal():
            raise ValueError(f"digital: the ADC, DAC, delay and jitter effects act on the cascade's controller; the"
                             f" {self.architecture} architecture runs an ideal one; allowed: the defaults")
        if self.architecture != "cascade" and self.disturbance.has_tone():
            raise ValueError(f"disturbance.tone_x, tone_i: the sensor tone enters before the cascade's analog filters"
                             f" (H_f, eq. 75, and the x filter); the {self.architecture} architecture samples without"
                             f" them; allowed: 0")
        if self.disturbance.has_tone() and self.disturbance.tone_frequency * self.integration.dt > 0.1 + 1e-12:
            raise ValueError(f"disturbance.tone_frequency = {self.disturbance.tone_frequency:g} Hz has fewer than 10"
                             f" integration steps per period (the analog filters would see a staircase, not a tone);"
                             f" allowed: <= 0.1/integration.dt = {0.1 / self.integration.dt:g} Hz")
        _check_excitation(self)
        if self.fuzzy.mass_min > self.fuzzy.mass_max:
            raise ValueError("fuzzy.mass_min must be <= fuzzy.mass_max")
        return self


def _check_excitation(cfg: "Config") -> None:
    """The excitation and the staircase are the cascade's (the identification experiments of the Pabst plant)."""
    ex = cfg.excitation
    if cfg.architecture != "cascade" and (not ex.is_off() or cfg.reference.kind == "staircase"):
        raise ValueError(f"excitation, reference.kind = 'staircase': the identification experiments run in the cascade"
                         f" architecture (got '{cfg.architecture}'); allowed: excitation.kind = 'off', held = false")
    if ex.held and ex.target != "v":
        raise ValueError(f"excitation.held: with the sphere held the coil voltage is the excitation; allowed:"
                         f" excitation.target = 'v' (got '{ex.target}')")
    if ex.held and not cfg.plant.D / 2 < ex.held_x < cfg.plant.x_max:
        raise ValueError(f"excitation.held_x = {ex.held_x:g} m is outside the travel; allowed: D/2 = {cfg.plant.D / 2:g}"
                         f" m < held_x < plant.x_max = {cfg.plant.x_max:g} m")
    if ex.kind in ("multisine", "chirp") and not ex.f_max > ex.f_min:
        raise ValueError(f"excitation.f_max must be > excitation.f_min (got [{ex.f_min:g}, {ex.f_max:g}] Hz)")
    if ex.kind in ("multisine", "chirp") and ex.f_max > 0.5 * cfg.sampling.f0:
        raise ValueError(f"excitation.f_max = {ex.f_max:g} Hz is above the Nyquist frequency; allowed: <= f0/2 ="
                         f" {0.5 * cfg.sampling.f0:g} Hz")
    if ex.target == "i_ref" and ex.kind != "off" and cfg.law.source.strip() and cfg.law.output == "v":
        raise ValueError("excitation.target = 'i_ref': a control law that sets v has no i_ref of the cascade's;"
                         " allowed: target 'v' or 'reference', or law.output = 'u'")


def reference_at_start(cfg: "Config") -> float:
    """The reference's value at t = 0 in the coordinates of ``initial.x``: r(0) of the profile (cascade,
    state feedback), 0 for the TS fuzzy regulator in relative coordinates (its reference is y0), else y0."""
    if cfg.architecture == "ts_fuzzy":
        return 0.0 if cfg.fuzzy.relative else float(cfg.plant.y0)
    r = cfg.reference
    from maglev.engine.common import REF_CODES, reference, staircase

    if r.kind == "staircase":
        return float(staircase(0.0, r.mean, r.amplitude, r.frequency, r.step_time, r.stairs))
    return float(reference(0.0, REF_CODES[r.kind], r.mean, r.amplitude, r.frequency, r.step_time))


# --------------------------------------------------------------------------------------------
# Loading, overrides and error messages
# --------------------------------------------------------------------------------------------
def list_presets() -> list[str]:
    """Names of the presets shipped with the package."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


def preset_title(name: str, lang: str = "pt") -> str:
    """A preset's title as a student reads it: ``title_pt`` in Portuguese (``title`` when it has none),
    ``title`` in English; its id when it has no title or does not load (a preset being written)."""
    try:
        cfg = load_config(name)
    except Exception:  # noqa: BLE001 - listed by its id, as before
        return name
    en = str(cfg.title or "").strip()
    pt = str(cfg.title_pt or "").strip() or en
    return (en if lang == "en" else pt) or name


MAX_DEPTH = 32  # nesting levels a configuration may have (the deepest real one has 3)


def _too_deep(value: Any, limit: int = MAX_DEPTH) -> bool:
    """Nested deeper than ``limit`` (lists and tables), checked without recursion."""
    stack = [(value, 0)]
    while stack:
        v, d = stack.pop()
        if d > limit:
            return True
        if isinstance(v, dict):
            stack.extend((x, d + 1) for x in v.values())
        elif isinstance(v, list):
            stack.extend((x, d + 1) for x in v)
    return False


def _read_file(path: Path) -> dict:
    """A TOML or JSON file; one ConfigError line for anything wrong with it, never a traceback (a non-UTF-8
    file, 1000 nested levels, a 5000-digit integer included)."""
    kind = path.suffix.lstrip(".") or "TOML"
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError([f"config file {path}: cannot be read ({exc.strerror})"]) from None
    except UnicodeDecodeError as exc:
        raise ConfigError([f"config file {path}: not UTF-8 text (byte {exc.start})"]) from None
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError([f"config file {path}: not valid {kind} ({exc})"]) from None
    except RecursionError:
        raise ConfigError([f"config file {path}: nested too deeply; allowed: <= {MAX_DEPTH} levels"]) from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ConfigError([f"config file {path}: not valid {kind} ({str(exc).split(';')[0]})"]) from None
    if _too_deep(data):
        raise ConfigError([f"config file {path}: nested too deeply; allowed: <= {MAX_DEPTH} levels"])
    if not isinstance(data, dict):
        raise ConfigError([f"config file {path}: expected a table of sections, got {type(data).__name__}"])
    return data


def preset_data(name: str) -> dict:
    """The raw dictionary of a shipped preset."""
    path = PRESET_DIR / f"{name}.toml"
    if not path.is_file() or "/" in name or "\\" in name:
        raise ConfigError([f"preset: unknown preset '{name}'; allowed: {', '.join(list_presets())}"])
    return _read_file(path)


def parse_value(text: str) -> Any:
    """A ``--set`` value: JSON/TOML literal if it parses (numbers, true/false, lists), else the string."""
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        return text
    except RecursionError:
        raise ValueError(f"nested too deeply; allowed: <= {MAX_DEPTH} levels") from None
    except ValueError as exc:  # an integer of more than 4300 digits
        raise ValueError(str(exc).split(";")[0]) from None
    if _too_deep(value):
        raise ValueError(f"nested too deeply; allowed: <= {MAX_DEPTH} levels")
    return value


def _set_dotted(data: dict, key: str, value: Any, model: type[BaseModel] = None) -> None:
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ConfigError([f"{key!r}: not a dotted field path (e.g. sampling.f0)"])
    cur = data
    for depth, part in enumerate(parts[:-1]):
        nxt = cur.get(part)
        if nxt is None:
            nxt = {}
            cur[part] = nxt
        elif not isinstance(nxt, dict):
            raise ConfigError([f"{'.'.join(parts[:depth + 1])}: is a value, not a section"])
        cur = nxt
    cur[parts[-1]] = value


def _walk_field(loc: tuple) -> Any:
    """The pydantic FieldInfo a validation error location points at, or None."""
    model: Any = Config
    info = None
    for part in loc:
        if isinstance(part, int) or model is None:
            return info
        fields = getattr(model, "model_fields", None)
        if fields is None:
            return info
        if part not in fields:
            # discriminated-union member names appear in the loc path
            return info
        info = fields[part]
        ann = info.annotation
        sub = None
        for cand in getattr(ann, "__args__", ()) or (ann,):
            if isinstance(cand, type) and issubclass(cand, BaseModel):
                sub = cand
        model = sub
    return info


def _allowed(info) -> str:
    if info is None:
        return ""
    parts = []
    for meta in info.metadata:
        for attr, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
            val = getattr(meta, attr, None)
            if val is not None:
                parts.append(f"{sym} {val:g}" if isinstance(val, (int, float)) else f"{sym} {val}")
    unit = ""
    if info.description and info.description.endswith("]") and "[" in info.description:
        unit = " " + info.description[info.description.rfind("[") + 1:-1]
    return f"; allowed: {' and '.join(parts)}{unit}" if parts else ""


def format_validation_error(err: ValidationError) -> list[str]:
    problems = []
    for e in err.errors():
        loc = tuple(p for p in e["loc"] if p not in ("pabst", "specht", "elias"))
        name = ".".join(str(p) for p in loc) or "config"
        msg = e["msg"]
        if e["type"] == "value_error":
            msg = msg.removeprefix("Value error, ")
            problems.append(msg if name == "config" else f"{name}: {msg}")
            continue
        if e["type"] == "extra_forbidden":
            problems.append(f"{name}: unknown field")
            continue
        got = e.get("input")
        got_s = f" (got {got!r})" if not isinstance(got, dict) else ""
        problems.append(f"{name}: {msg[0].lower() + msg[1:]}{got_s}{_allowed(_walk_field(loc))}")
    return problems


def build_config(data: dict) -> Config:
    try:
        cfg = Config.model_validate(data)
    except ValidationError as err:
        raise ConfigError(format_validation_error(err)) from None
    if cfg.law.source.strip():
        if cfg.architecture != "cascade":
            raise ConfigError([f"law.source: a control law runs in the cascade architecture (got '{cfg.architecture}')"],
                              [f"law.source: uma lei de controle roda na arquitetura cascade (recebido '{cfg.architecture}')"])
        check_law(cfg.law.source, cfg.law.output)  # a LawError is a ConfigError, with its lines in Portuguese
    return cfg


def _check_finite(key: str, value: Any) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError([f"{key}: must be a finite number (got {value!r})"])


def load_config(preset: str | None = None, *, config_file: str | Path | None = None,
                overrides: dict[str, Any] | None = None, base: dict | None = None) -> Config:
    """Build a validated :class:`Config`.

    Parameters
    ----------
    preset : str, optional
        Name of a shipped preset (``maglev-lab simulate --preset NAME``).
    config_file : path, optional
        A TOML or JSON file, merged over the preset (same layout as the presets).
    overrides : dict, optional
        ``{"dotted.key": value}``; applied last.
    base : dict, optional
        A raw configuration dictionary to start from instead of a preset.
    """
    data: dict = {}
    if base is not None:
        data = json.loads(json.dumps(base))
    if preset is not None:
        data = preset_data(preset)
    if config_file is not None:
        _deep_merge(data, _read_file(Path(config_file)))
    for key, value in (overrides or {}).items():
        _check_finite(key, value)
        _set_dotted(data, key, value)
    return build_config(data)


def _deep_merge(dst: dict, src: dict) -> None:
    for key, val in src.items():
        if isinstance(val, dict) and isinstance(dst.get(key), dict):
            _deep_merge(dst[key], val)
        else:
            dst[key] = val


def with_overrides(cfg: Config, overrides: dict[str, Any]) -> Config:
    """A new validated config: ``cfg`` with dotted overrides applied (``cfg`` is left as it was)."""
    return load_config(base=cfg.model_dump(mode="json"), overrides=overrides)


def config_value(cfg: Config, key: str) -> Any:
    """The value of a dotted key (``plant.mass``) in a configuration (KeyError if it names no field)."""
    obj: Any = cfg
    for part in key.split("."):
        if not hasattr(obj, part):
            raise KeyError(key)
        obj = getattr(obj, part)
    return obj
