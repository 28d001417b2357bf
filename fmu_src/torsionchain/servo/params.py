"""The servo drive's parameters: :class:`ServoParams` and the ``[servo]`` table of a file.

All values are SI and on the motor axis (the chain's reduced coordinates, eq 1): angles in rad,
speeds in rad/s, torques in N·m.  Only numpy is imported.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from ..params import ParameterError, check_finite, check_nonnegative, check_positive, reject_unknown

__all__ = ["ServoParams", "servo_from_mapping", "FEEDBACKS", "CURRENT_LOOPS"]

#: where the position loop takes its feedback: the motor (semi-closed loop) or the load (full closed loop)
FEEDBACKS = ("motor", "load")
#: the current loop: a first-order lag ``T_i`` or the DC motor's armature under a PI current controller
CURRENT_LOOPS = ("lag", "armature")


@dataclass(frozen=True)
class ServoParams:
    """A cascade position controller around the chain's rotor.

    Position controller (P): ``w_cmd = Kv (phi_ref - y_p) + ff_velocity w_ref``, where ``y_p`` is the
    rotor angle ``phi_0`` (``feedback = "motor"``, semi-closed loop) or the actuating element's
    ``phi_N`` (``feedback = "load"``, full closed loop).  Speed controller (PI on the motor speed
    ``w_0``): ``M_cmd = Kp (e_w + z / Tn) + ff_acceleration J_tot a_ref``, ``z' = e_w = w_cmd - w_0``
    (``Tn = 0``: P only), with ``J_tot = sum J*_s`` the chain's whole reduced inertia.  The current
    loop delivers the rotor torque ``M_0`` from ``M_cmd``.

    Parameters
    ----------
    Kv : float
        Position loop gain [1/s], >= 0.
    Kp : float
        Speed loop gain [N·m·s/rad], > 0.
    Tn : float
        Speed integrator time [s], >= 0 (0: no integral action).
    ff_velocity : float
        Velocity feedforward [-], >= 0 (1: the full command speed).
    ff_acceleration : float
        Acceleration (torque) feedforward as a fraction of ``J_tot`` [-], >= 0.
    current : {"lag", "armature"}
        ``"lag"``: ``T_i M_0' + M_0 = M_cmd`` (``T_i = 0``: ``M_0 = M_cmd``).  ``"armature"``: the
        DC motor ``L di/dt = u - R i - kt w_0``, ``M_0 = kt i``, under a PI current controller
        ``u = Kpi (i_cmd - i + zi / Tni)``, ``zi' = i_cmd - i``, ``i_cmd = M_cmd / kt``.
    T_i : float
        Current loop time constant [s], >= 0 (``current = "lag"``).
    R, L, kt : float
        Armature resistance [Ohm], inductance [H], torque constant [N·m/A = V·s/rad] (``"armature"``).
    Kpi : float
        Current controller gain [V/A] (``"armature"``).
    Tni : float
        Current controller integrator time [s], >= 0 (0: P only) (``"armature"``).
    M_max : float
        Torque limit [N·m], >= 0 (0: none).  The analysis is linear: the limit is only compared
        with the peak torque and reported.
    feedback : {"motor", "load"}
        The position feedback.
    Ts : float
        Controller sample time [s], >= 0 (0: continuous).  Sampled: the measurements are taken at
        ``k Ts``, the command is computed from them and applied one sample later, held (ZOH).
    """

    Kv: float = 50.0
    Kp: float = 600.0
    Tn: float = 0.02
    ff_velocity: float = 0.0
    ff_acceleration: float = 0.0
    current: str = "lag"
    T_i: float = 2e-4
    R: float = 0.2
    L: float = 2e-3
    kt: float = 4.0
    Kpi: float = 20.0
    Tni: float = 2e-3
    M_max: float = 0.0
    feedback: str = "motor"
    Ts: float = 0.0

    def __post_init__(self):
        check_nonnegative("servo.Kv", self.Kv)
        check_positive("servo.Kp", self.Kp)
        for k in ("Tn", "ff_velocity", "ff_acceleration", "T_i", "Tni", "M_max", "Ts"):
            object.__setattr__(self, k, check_nonnegative(f"servo.{k}", getattr(self, k)))
        for k in ("R", "L", "kt", "Kpi"):
            object.__setattr__(self, k, check_positive(f"servo.{k}", getattr(self, k)))
        object.__setattr__(self, "Kv", float(self.Kv))
        object.__setattr__(self, "Kp", float(self.Kp))
        if self.feedback not in FEEDBACKS:
            raise ParameterError("servo.feedback", self.feedback, f"must be one of {', '.join(FEEDBACKS)}")
        if self.current not in CURRENT_LOOPS:
            raise ParameterError("servo.current", self.current, f"must be one of {', '.join(CURRENT_LOOPS)}")

    @property
    def sampled(self) -> bool:
        return self.Ts > 0.0

    def with_(self, **changes) -> "ServoParams":
        """A copy with ``changes`` (validated again)."""
        return replace(self, **changes)

    def as_dict(self) -> dict:
        return asdict(self)


#: the ``[servo]`` keys and whether each is a string
_KEYS = {k: isinstance(v, str) for k, v in asdict(ServoParams()).items()}


def servo_from_mapping(t: dict, defaults: dict | None = None) -> ServoParams:
    """:class:`ServoParams` from a file's ``[servo]`` table; a missing key takes its default and is
    recorded in ``defaults`` (``servo.<key>`` → value).  An unknown key, a string where a number
    belongs (or the reverse) raise :class:`~torsionchain.params.ParameterError` naming the field."""
    if not isinstance(t, dict):
        raise ParameterError("servo", t, "must be a table")
    reject_unknown("servo", t, set(_KEYS))
    defaults = {} if defaults is None else defaults
    base = ServoParams()
    values = {}
    for k, is_str in _KEYS.items():
        if k not in t:
            defaults[f"servo.{k}"] = getattr(base, k)
            continue
        v = t[k]
        if is_str and not isinstance(v, str):
            raise ParameterError(f"servo.{k}", v, "must be a string")
        if not is_str:
            check_finite(f"servo.{k}", v)
        values[k] = v
    return ServoParams(**values)
