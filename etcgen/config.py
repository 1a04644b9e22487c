"""Throttle parameter file: loading, validation and derived constants.

The parameter file is TOML with one table per section (see ``etcgen/data/throttle_default.toml``).
Every section is a frozen dataclass whose fields carry their allowed range in ``metadata``; the
loader is generic over them, so the dataclasses are the single definition of the file format.
All interfaces speak SI units with degrees for angles; torques, speeds and the inertia are referred
to the motor side, as in the paper.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from etcgen import __version__

DEFAULT_CONFIG_NAME = "throttle_default.toml"


class ConfigError(ValueError):
    """A parameter file is malformed or non-physical; the message names field, value and range."""


def _num(lo: float, hi: float, unit: str, *, lo_open: bool = False, hi_open: bool = False) -> Any:
    """Field with an allowed range; ``lo_open``/``hi_open`` exclude the bound itself."""
    return field(
        metadata={"lo": lo, "hi": hi, "unit": unit, "lo_open": lo_open, "hi_open": hi_open}
    )


def _flag() -> Any:
    return field(metadata={"unit": "bool"})


def _choice(*choices: str) -> Any:
    return field(metadata={"unit": "choice", "choices": choices})


INF = math.inf


@dataclass(frozen=True)
class Sampling:
    T_s: float = _num(1e-4, 0.1, "s")


@dataclass(frozen=True)
class Motor:
    R_a_ohm: float = _num(0.0, 100.0, "ohm", lo_open=True)
    L_a_H: float = _num(0.0, 1.0, "H", lo_open=True)
    K_t_Nm_per_A: float = _num(0.0, 10.0, "N m/A", lo_open=True)
    K_v_V_s_per_rad: float = _num(0.0, 10.0, "V s/rad", lo_open=True)
    K_ch: float = _num(0.0, 100.0, "V/V", lo_open=True)
    J_kg_m2: float = _num(0.0, 1.0, "kg m^2", lo_open=True)
    gear_ratio: float = _num(1.0, 1000.0, "motor rad per plate rad")


@dataclass(frozen=True)
class Friction:
    M_C_Nm: float = _num(0.0, 10.0, "N m", lo_open=True)
    theta_ps_deg: float = _num(0.0, 10.0, "deg", lo_open=True)
    sigma1_Nm_s_per_rad: float = _num(0.0, 1.0, "N m s/rad")
    gamma: float = _num(0.0, 0.5, "1 (relative to M_C)", lo_open=True)
    epsilon: float = _num(0.0, 0.5, "1 (relative to M_C)", lo_open=True)
    omega_m0_rad_s: float = _num(0.0, 1000.0, "rad/s", lo_open=True)
    K_m: float = _num(0.0, 100.0, "rad/(N m s)")


@dataclass(frozen=True)
class Spring:
    theta_LH_deg: float = _num(-180.0, 180.0, "deg")
    lh_half_width_deg: float = _num(0.0, 5.0, "deg", lo_open=True)
    above_preload_Nm: float = _num(0.0, 10.0, "N m", lo_open=True)
    above_slope_Nm_per_deg: float = _num(0.0, 1.0, "N m/deg")
    below_preload_Nm: float = _num(0.0, 10.0, "N m", lo_open=True)
    below_slope_Nm_per_deg: float = _num(0.0, 1.0, "N m/deg")


@dataclass(frozen=True)
class Travel:
    theta_min_deg: float = _num(-180.0, 180.0, "deg")
    theta_max_deg: float = _num(-180.0, 180.0, "deg")


@dataclass(frozen=True)
class Limits:
    omega_max_rad_s: float = _num(0.0, 1e5, "rad/s", lo_open=True)
    i_a_max_A: float = _num(0.0, 1000.0, "A", lo_open=True)
    u_max_V: float = _num(0.0, 1000.0, "V", lo_open=True)
    du_max_V: float = _num(0.0, 2000.0, "V", lo_open=True)


@dataclass(frozen=True)
class Sensor:
    quantum_deg: float = _num(0.0, 10.0, "deg", lo_open=True)
    offset_deg: float = _num(-10.0, 10.0, "deg")
    noise_std_deg: float = _num(0.0, 10.0, "deg")
    min_deg: float = _num(-360.0, 360.0, "deg")
    max_deg: float = _num(-360.0, 360.0, "deg")


@dataclass(frozen=True)
class Load:
    m_L_Nm: float = _num(-10.0, 10.0, "N m")


@dataclass(frozen=True)
class Prefilter:
    enabled: bool = _flag()
    alpha: float = _num(0.0, 1.0, "1", hi_open=True)
    rest_snap: bool = _flag()
    far_side_snap: bool = _flag()
    stop_inset_deg: float = _num(0.0, 1.0, "deg")
    rest_samples: int = _num(0, 1000, "samples, 0: off")


@dataclass(frozen=True)
class Design:
    i_a_max_A: float = _num(0.0, 1000.0, "A", lo_open=True)
    omega_max_rad_s: float = _num(0.0, 1e5, "rad/s", lo_open=True)
    tracking_omega_rad_s: float = _num(0.0, 100.0, "rad/s", lo_open=True)
    tracking_error_deg: float = _num(0.0, 10.0, "deg", lo_open=True)
    levels: int = _num(0, 50, "levels")
    delta_contraction: float = _num(0.0, 1.0, "1", hi_open=True)
    m_f_scale: float = _num(1.0, 1e8, "1")
    armature_model: str = _choice("delay", "static")
    stop_model: str = _choice("composite", "sticking")
    switch_subdivisions: int = _num(1, 8, "sub-intervals per sample")
    target_margin: float = _num(0.0, 0.1, "internal units (deg, rad/s, V, scaled N m)")
    level_cap: int = _num(1, 100000, "regions per level")
    law_flash_kib: int = _num(1, 2**22, "KiB")


@dataclass(frozen=True)
class Authority:
    rest_samples: int = _num(0, 1000, "samples, 0: off")
    margin_M_C: float = _num(0.0, 10.0, "1 (relative to M_C)")
    gain_min: float = _num(0.1, 1.0, "1")
    gain_max: float = _num(1.0, 10.0, "1")


@dataclass(frozen=True)
class Firmware:
    law_work_budget: int = _num(0, 2**31, "work units (Cortex-M4 instructions) per step, 0: none")


@dataclass(frozen=True)
class Ukf:
    alpha: float = _num(0.0, 1.0, "1", lo_open=True)
    beta: float = _num(0.0, 10.0, "1")
    kappa: float = _num(0.0, 10.0, "1")
    p0_omega_rad_s: float = _num(0.0, 1e3, "rad/s", lo_open=True)
    p0_m_f_Nm: float = _num(0.0, 10.0, "N m", lo_open=True)
    q_omega_rad_s: float = _num(0.0, 1e3, "rad/s per sample", lo_open=True)
    q_theta_deg: float = _num(0.0, 10.0, "deg per sample", lo_open=True)
    q_m_f_Nm: float = _num(0.0, 10.0, "N m per sample", lo_open=True)
    load_state: bool = _flag()
    p0_m_L_Nm: float = _num(0.0, 10.0, "N m", lo_open=True)
    q_m_L_Nm: float = _num(0.0, 10.0, "N m per sample", lo_open=True)
    q_m_L_moving_Nm: float = _num(0.0, 10.0, "N m per sample, 0: none")
    moving_omega_rad_s: float = _num(0.0, 1e4, "rad/s")
    friction_state: bool = _flag()
    p0_d_f: float = _num(0.0, 1.0, "1 (share of the model's friction)", lo_open=True)
    q_d_f: float = _num(0.0, 1.0, "1 per sample", lo_open=True)
    load_rest_samples: int = _num(0, 1000, "samples of an unchanged reading, 0: never")
    slide_omega_rad_s: float = _num(0.0, 1e4, "rad/s")
    quantised_update: bool = _flag()
    model_error_deg: float = _num(0.0, 10.0, "deg")
    model_error_deg_per_rad_s: float = _num(0.0, 1.0, "deg per rad/s")
    gate_sigma: float = _num(1.0, 100.0, "standard deviations")
    gate_reacquire: int = _num(1, 1000, "consecutive gated samples")
    switch_subdivisions: int = _num(1, 8, "sub-intervals per sample")


SECTIONS: dict[str, type] = {
    "sampling": Sampling,
    "motor": Motor,
    "friction": Friction,
    "spring": Spring,
    "travel": Travel,
    "limits": Limits,
    "sensor": Sensor,
    "load": Load,
    "prefilter": Prefilter,
    "design": Design,
    "ukf": Ukf,
    "authority": Authority,
    "firmware": Firmware,
}


#: The sections the synthesis (model, augmented system, sets) reads; the law depends on no other.
SYNTHESIS_SECTIONS = ("sampling", "motor", "friction", "spring", "travel", "limits", "design")


def _hash(params: dict[str, Any], options: dict[str, Any]) -> str:
    payload = {"params": params, "etcgen": __version__, "options": options}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class ThrottleParams:
    """A validated throttle parameter set (immutable). Derived constants are properties."""

    sampling: Sampling
    motor: Motor
    friction: Friction
    spring: Spring
    travel: Travel
    limits: Limits
    sensor: Sensor
    load: Load
    prefilter: Prefilter
    design: Design
    ukf: Ukf
    authority: Authority
    firmware: Firmware

    # ---- derived constants (paper symbols) -------------------------------------------------
    @property
    def T(self) -> float:
        return self.sampling.T_s

    @property
    def K_1(self) -> float:
        """Gear ratio K_1 = 1/N: plate rad per motor rad (eq. 5)."""
        return 1.0 / self.motor.gear_ratio

    @property
    def deg_per_motor_rad(self) -> float:
        """Plate degrees per motor radian: eq. (5) with the 180/pi the printed paper omits."""
        return 180.0 / math.pi * self.K_1

    @property
    def K_f(self) -> float:
        """Presliding stiffness [N m / motor rad], eq. (10) with K_1 placed physically.

        m_f reaches M_C after theta_ps of PLATE travel, i.e. theta_ps/deg_per_motor_rad motor
        radians. (The printed eq. (10) divides by K_1 instead of multiplying.)
        """
        return self.friction.M_C_Nm * self.deg_per_motor_rad / self.friction.theta_ps_deg

    @property
    def T_m(self) -> float:
        """Electromechanical time constant J R_a / (K_t K_v) [s]."""
        m = self.motor
        return m.J_kg_m2 * m.R_a_ohm / (m.K_t_Nm_per_A * m.K_v_V_s_per_rad)

    @property
    def T_a(self) -> float:
        """Armature time constant L_a / R_a [s]."""
        return self.motor.L_a_H / self.motor.R_a_ohm

    @property
    def stop_speed_one_sample(self) -> float:
        """Largest motor speed friction alone stops within one sample, M_C T / J [rad/s]."""
        return self.friction.M_C_Nm * self.T / self.motor.J_kg_m2

    @property
    def emf_damping(self) -> float:
        """Back-EMF damping K_t K_v / R_a [N m s/rad] (eq. 8 substituted into eq. 4)."""
        m = self.motor
        return m.K_t_Nm_per_A * m.K_v_V_s_per_rad / m.R_a_ohm

    @property
    def presliding_omega_n(self) -> float:
        """Natural frequency of the presliding mode sqrt(K_f / J) [rad/s]."""
        return math.sqrt(self.K_f / self.motor.J_kg_m2)

    @property
    def presliding_zeta(self) -> float:
        """Damping ratio of the presliding mode from sigma_1 and back-EMF (spring slope ignored)."""
        c = self.friction.sigma1_Nm_s_per_rad + self.emf_damping
        return c / (2.0 * math.sqrt(self.K_f * self.motor.J_kg_m2))

    @property
    def volt_per_Nm(self) -> float:
        """Steady voltage per N m of applied torque at rest, R_a / (K_t K_ch) (eqs. 2, 8)."""
        m = self.motor
        return m.R_a_ohm / (m.K_t_Nm_per_A * m.K_ch)

    @property
    def no_load_speed(self) -> float:
        """Motor speed at full voltage and no torque, K_ch u_max / K_v [rad/s]."""
        m = self.motor
        return m.K_ch * self.limits.u_max_V / m.K_v_V_s_per_rad

    @property
    def lh_low_deg(self) -> float:
        return self.spring.theta_LH_deg - self.spring.lh_half_width_deg

    @property
    def lh_high_deg(self) -> float:
        return self.spring.theta_LH_deg + self.spring.lh_half_width_deg

    def spring_torque(self, theta_deg: float) -> float:
        """Return-spring torque m_S(theta) [N m], eq. (7): three continuous affine segments."""
        s = self.spring
        lo, hi = self.lh_low_deg, self.lh_high_deg
        below_at_lo = -s.below_preload_Nm + s.below_slope_Nm_per_deg * (lo - s.theta_LH_deg)
        above_at_hi = s.above_preload_Nm + s.above_slope_Nm_per_deg * (hi - s.theta_LH_deg)
        if theta_deg < lo:
            return -s.below_preload_Nm + s.below_slope_Nm_per_deg * (theta_deg - s.theta_LH_deg)
        if theta_deg > hi:
            return s.above_preload_Nm + s.above_slope_Nm_per_deg * (theta_deg - s.theta_LH_deg)
        return below_at_lo + (above_at_hi - below_at_lo) * (theta_deg - lo) / (hi - lo)

    def current_to_move(self, theta_deg: float) -> float:
        """Armature current needed to start moving away from the spring's pull at theta [A]."""
        return (abs(self.spring_torque(theta_deg)) + self.friction.M_C_Nm) / self.motor.K_t_Nm_per_A

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {name: dataclasses.asdict(getattr(self, name)) for name in SECTIONS}

    def canonical_json(self) -> str:
        """Canonical text of the parameters: sorted keys, floats by repr (round-trip exact)."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    def hash(self, **options: Any) -> str:
        """Stable hash of parameters + etcgen version + options; keys every derived artifact."""
        return _hash(self.to_dict(), options)

    def synthesis_dict(self) -> dict[str, dict[str, Any]]:
        """The sections the synthesis reads (``SYNTHESIS_SECTIONS``)."""
        d = self.to_dict()
        return {name: d[name] for name in SYNTHESIS_SECTIONS}

    def synthesis_hash(self, **options: Any) -> str:
        """Hash of the synthesis sections only: it keys the controller cache, so that retuning
        the estimator, the prefilter or the sensor range does not synthesise the law again."""
        return _hash(self.synthesis_dict(), options)

    def replace(self, section: str, **values: Any) -> ThrottleParams:
        """A copy with some fields of one section changed, validated again."""
        d = self.to_dict()
        if section not in d:
            raise ConfigError(f"unknown section [{section}]; allowed: {', '.join(SECTIONS)}")
        for key in values:
            if key not in d[section]:
                raise ConfigError(f"unknown field {section}.{key}")
        d[section].update(values)
        return params_from_dict(d)


# ---- loading -------------------------------------------------------------------------------


def default_config_path() -> Path:
    return Path(str(resources.files("etcgen.data").joinpath(DEFAULT_CONFIG_NAME)))


def load_params(path: str | Path | None = None) -> ThrottleParams:
    """Load and validate a parameter file (default: the shipped throttle)."""
    p = default_config_path() if path is None else Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read parameter file {p}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return params_from_dict(data)


def params_from_dict(data: dict[str, Any]) -> ThrottleParams:
    """Build ThrottleParams from a nested dict, checking every field and the cross-field physics."""
    unknown = sorted(set(data) - set(SECTIONS))
    if unknown:
        raise ConfigError(
            f"unknown section [{unknown[0]}]; allowed sections: {', '.join(SECTIONS)}"
        )
    sections = {}
    for name, cls in SECTIONS.items():
        if name not in data:
            raise ConfigError(f"missing section [{name}]")
        if not isinstance(data[name], dict):
            raise ConfigError(f"[{name}] must be a table, got {data[name]!r}")
        sections[name] = _build_section(name, cls, data[name])
    params = ThrottleParams(**sections)
    _check_physics(params)
    return params


def stored_params(data: dict[str, Any]) -> ThrottleParams:
    """Parameters stored by an earlier run (an artifact's ``meta["params"]``): fields added since
    to the sections the synthesis does not read (estimator, prefilter, sensor, load) take the
    shipped default's values; the synthesis sections must be complete."""
    default = load_params().to_dict()
    merged = {
        name: dict(data.get(name, {})) if name in SYNTHESIS_SECTIONS else sec | data.get(name, {})
        for name, sec in default.items()
    }
    return params_from_dict(merged)


def _build_section(name: str, cls: type, raw: dict[str, Any]) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        raise ConfigError(
            f"unknown field {name}.{unknown[0]}; allowed fields of [{name}]: {', '.join(fields)}"
        )
    values = {}
    for key, f in fields.items():
        if key not in raw:
            raise ConfigError(f"missing field {name}.{key} ({f.metadata['unit']})")
        values[key] = _check_value(f"{name}.{key}", f, raw[key])
    return cls(**values)


def _check_value(where: str, f: dataclasses.Field[Any], value: Any) -> Any:
    meta = f.metadata
    if meta["unit"] == "choice":
        if value not in meta["choices"]:
            allowed = ", ".join(repr(c) for c in meta["choices"])
            raise ConfigError(f"{where} = {value!r}: allowed values {allowed}")
        return value
    if meta["unit"] == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where} = {value!r}: must be true or false")
        return value
    want_int = f.type in (int, "int")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "an integer" if want_int else "a number"
        raise ConfigError(f"{where} = {value!r}: must be {kind} ({meta['unit']})")
    if want_int and not isinstance(value, int):
        raise ConfigError(f"{where} = {value!r}: must be an integer")
    if not math.isfinite(value):
        raise ConfigError(f"{where} = {value!r}: must be finite")
    lo, hi = meta["lo"], meta["hi"]
    bad_lo = value <= lo if meta["lo_open"] else value < lo
    bad_hi = value >= hi if meta["hi_open"] else value > hi
    if bad_lo or bad_hi:
        lb = "(" if meta["lo_open"] else "["
        rb = ")" if meta["hi_open"] else "]"
        raise ConfigError(f"{where} = {value!r} {meta['unit']}: allowed range {lb}{lo}, {hi}{rb}")
    return int(value) if want_int else float(value)


def _check_physics(p: ThrottleParams) -> None:
    """Cross-field checks: each names the field, its value and what the physics allows."""
    t, s = p.travel, p.spring
    if not t.theta_min_deg < t.theta_max_deg:
        raise ConfigError(
            f"travel.theta_max_deg = {t.theta_max_deg}: must exceed travel.theta_min_deg = "
            f"{t.theta_min_deg} (empty angle range)"
        )
    if not (t.theta_min_deg < p.lh_low_deg and p.lh_high_deg < t.theta_max_deg):
        raise ConfigError(
            f"spring.theta_LH_deg = {s.theta_LH_deg}: the LH band [{p.lh_low_deg}, "
            f"{p.lh_high_deg}] must lie inside the travel ({t.theta_min_deg}, {t.theta_max_deg})"
        )
    for side in ("above", "below"):
        preload = getattr(s, f"{side}_preload_Nm")
        if preload <= p.friction.M_C_Nm:
            raise ConfigError(
                f"spring.{side}_preload_Nm = {preload}: must exceed friction.M_C_Nm = "
                f"{p.friction.M_C_Nm}, else the spring cannot return the plate to limp-home"
            )
    need = max(p.current_to_move(t.theta_min_deg), p.current_to_move(t.theta_max_deg))
    if p.limits.i_a_max_A < need:
        raise ConfigError(
            f"limits.i_a_max_A = {p.limits.i_a_max_A} A: must be at least {need:.4g} A, the "
            "current that moving the plate needs at the ends of travel (|m_S| + M_C)/K_t"
        )
    if p.design.i_a_max_A > p.limits.i_a_max_A:
        raise ConfigError(
            f"design.i_a_max_A = {p.design.i_a_max_A}: allowed range (0, limits.i_a_max_A = "
            f"{p.limits.i_a_max_A}]"
        )
    if p.design.i_a_max_A < need:
        raise ConfigError(
            f"design.i_a_max_A = {p.design.i_a_max_A} A: must be at least {need:.4g} A, the "
            "current that moving the plate needs at the ends of travel (|m_S| + M_C)/K_t"
        )
    if p.design.omega_max_rad_s > p.limits.omega_max_rad_s:
        raise ConfigError(
            f"design.omega_max_rad_s = {p.design.omega_max_rad_s}: allowed range (0, "
            f"limits.omega_max_rad_s = {p.limits.omega_max_rad_s}]"
        )
    if p.design.tracking_omega_rad_s >= p.design.omega_max_rad_s:
        raise ConfigError(
            f"design.tracking_omega_rad_s = {p.design.tracking_omega_rad_s}: must be below "
            f"design.omega_max_rad_s = {p.design.omega_max_rad_s}"
        )
    if p.limits.du_max_V > 2 * p.limits.u_max_V:
        raise ConfigError(
            f"limits.du_max_V = {p.limits.du_max_V}: allowed range (0, 2 u_max = "
            f"{2 * p.limits.u_max_V}]"
        )
    sen = p.sensor
    if not (sen.min_deg <= t.theta_min_deg and t.theta_max_deg <= sen.max_deg):
        raise ConfigError(
            f"sensor.min_deg/max_deg = [{sen.min_deg}, {sen.max_deg}]: must contain the travel "
            f"[{t.theta_min_deg}, {t.theta_max_deg}]"
        )
    if 2 * s.lh_half_width_deg >= t.theta_max_deg - t.theta_min_deg:
        raise ConfigError(
            f"spring.lh_half_width_deg = {s.lh_half_width_deg}: band wider than travel"
        )
