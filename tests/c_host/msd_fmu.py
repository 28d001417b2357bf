"""A small pythonfmu Co-Simulation FMU for testing the hosts themselves:
a damped mass on a spring, x'' = F - c x' - k x, advanced by one classical RK4
step per communication step, with numpy (so the host must provide it).

Build: pythonfmu build -f msd_fmu.py --no-external-tool --handle-state --serialize-state
A step size <= 0 is refused: logged with fmi2Error and do_step returns False,
which pythonfmu 0.7.0 reports as fmi2Discard.

Failure injection for the host tests, by environment variable (the host
process passes its environment on to the embedded interpreter):
MSD_FMU_FAIL=instantiate raises in __init__ (fmi2Instantiate fails),
MSD_FMU_FAIL=step:<t> raises in do_step at current_time >= t (fmi2Fatal).
"""
import os

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status


class MassSpringDamper(Fmi2Slave):
    description = "damped mass-spring test FMU (torsionchain host tests)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._fail = os.environ.get("MSD_FMU_FAIL", "")
        if self._fail == "instantiate":
            raise RuntimeError("MSD_FMU_FAIL=instantiate: refusing to instantiate")
        self.F = 0.0
        self.k = 40.0
        self.c = 0.3
        self.x = 0.1
        self.v = 0.0
        self.a = 0.0
        self.register_variable(Real("F", causality=Fmi2Causality.input))
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("c", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self.register_variable(Real("v", causality=Fmi2Causality.output))
        self.register_variable(Real("a", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.a = self.F - self.c * self.v - self.k * self.x
        # a print to stdout, as model code may do: hosts must keep it out of results
        print(f"MassSpringDamper: initialized, F={self.F!r}", flush=True)

    def do_step(self, current_time, step_size):
        if not step_size > 0:
            self.log(f"step size must be > 0, got {step_size!r} at t={current_time!r}",
                     status=Fmi2Status.error)
            return False
        if self._fail.startswith("step:") and current_time >= float(self._fail[5:]):
            raise RuntimeError(f"MSD_FMU_FAIL={self._fail}: failing at t={current_time!r}")
        h = step_size
        A = np.array([[0.0, 1.0], [-self.k, -self.c]])
        b = np.array([0.0, self.F])
        s = np.array([self.x, self.v])
        k1 = A @ s + b
        k2 = A @ (s + 0.5 * h * k1) + b
        k3 = A @ (s + 0.5 * h * k2) + b
        k4 = A @ (s + h * k3) + b
        s = s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.x, self.v = float(s[0]), float(s[1])
        self.a = self.F - self.c * self.v - self.k * self.x
        return True
