"""Independent references for the servo tests: the servo axis assembled with python-control.

Each block is written here from the equations of docs/servo.md -- the chain from its
``state_space()`` (eq 11), the current loop, the PI speed controller, the P position controller, the
computation delay -- and connected by name with :func:`control.interconnect`; nothing of
``torsionchain.servo.model`` is used.  The sampled loop discretizes the continuous plant with
:func:`control.c2d` (zero-order hold).
"""
from __future__ import annotations

import control as ct
import numpy as np


def chain_block(chain):
    """The free chain (eq 11): inputs M0, MN; outputs phi0, w0, phiN."""
    A, B = chain.free().state_space()
    nb = chain.n_bodies
    C = np.zeros((3, 2 * nb))
    C[0, 0], C[1, nb], C[2, nb - 1] = 1.0, 1.0, 1.0
    return ct.ss(A, B, C, np.zeros((3, 2)), inputs=["M0", "MN"], outputs=["phi0", "w0", "phiN"], name="chain")


def current_block(servo):
    """M_cmd -> M0: the lag ``T_i M0' + M0 = M_cmd`` or the armature ``L i' = u - R i - kt w0`` under
    ``u = Kpi (i_cmd - i) + Kpi/Tni zi``, ``zi' = i_cmd - i``, ``i_cmd = M_cmd / kt``, ``M0 = kt i``."""
    if servo.current == "lag":
        if servo.T_i == 0.0:
            return ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0]], inputs=["Mcmd"],
                         outputs=["M0"], name="current")
        return ct.ss([[-1.0 / servo.T_i]], [[1.0 / servo.T_i]], [[1.0]], [[0.0]], inputs=["Mcmd"], outputs=["M0"],
                     name="current")
    R, L, kt, Kpi, Tni = servo.R, servo.L, servo.kt, servo.Kpi, servo.Tni
    ki = Kpi / Tni if Tni > 0 else 0.0
    # states (i, zi); inputs (Mcmd, w0)
    A = [[-(R + Kpi) / L, ki / L], [-1.0, 0.0]]
    B = [[Kpi / (kt * L), -kt / L], [1.0 / kt, 0.0]]
    return ct.ss(A, B, [[kt, 0.0]], [[0.0, 0.0]], inputs=["Mcmd", "w0"], outputs=["M0"], name="current")


def plant_block(chain, servo):
    """The chain behind its current loop: inputs Mcmd, MN; outputs phi0, w0, phiN."""
    return ct.interconnect([chain_block(chain), current_block(servo)], inplist=["Mcmd", "MN"],
                           outlist=["phi0", "w0", "phiN"], inputs=["Mcmd", "MN"], outputs=["phi0", "w0", "phiN"],
                           name="plant")


def sampled_plant(chain, servo):
    """:func:`plant_block` discretized at ``servo.Ts`` by :func:`control.c2d` (zero-order hold)."""
    d = ct.c2d(plant_block(chain, servo), servo.Ts, "zoh")
    return ct.ss(d.A, d.B, d.C, d.D, dt=servo.Ts, inputs=["Mcmd", "MN"], outputs=["phi0", "w0", "phiN"], name="plant")


def closed_loop(chain, servo):
    """The closed loop, inputs (phi_ref, w_ref, a_ref, MN), outputs (phi0, w0, phiN, Mcmd)."""
    Ts = servo.Ts
    dt = Ts if Ts > 0 else 0
    pl = plant_block(chain, servo)
    if Ts > 0:
        pl = sampled_plant(chain, servo)
        delay = ct.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], dt=Ts, inputs=["c"], outputs=["Mcmd"], name="delay")
        pi_a, pi_b = 1.0, Ts                             # z_{k+1} = z_k + Ts e_k
        out_name = "c"
    else:
        delay = None
        pi_a, pi_b = 0.0, 1.0                            # z' = e
        out_name = "Mcmd"
    kz = servo.Kp / servo.Tn if servo.Tn > 0 else 0.0
    pi = ct.ss([[pi_a]], [[pi_b]], [[kz]], [[servo.Kp]], dt=dt, inputs=["ew"], outputs=["Mfb"], name="pi")
    yp = "phi0" if servo.feedback == "motor" else "phiN"
    jt = servo.ff_acceleration * float(np.sum(chain.J))
    sums = [
        ct.summing_junction(inputs=["wpos", "wff", "-w0"], output="ew", dt=dt, name="s_ew"),
        ct.summing_junction(inputs=["Mfb", "Mff"], output=out_name, dt=dt, name="s_m"),
        ct.summing_junction(inputs=["phi_ref", "-" + yp], output="ep", dt=dt, name="s_p"),
        ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[servo.Kv]], dt=dt, inputs=["ep"],
              outputs=["wpos"], name="kv"),
        ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[servo.ff_velocity]], dt=dt, inputs=["w_ref"],
              outputs=["wff"], name="ffv"),
        ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[jt]], dt=dt, inputs=["a_ref"],
              outputs=["Mff"], name="ffa"),
    ]
    blocks = [pl, pi, *sums] + ([delay] if delay is not None else [])
    return ct.interconnect(blocks, inplist=["phi_ref", "w_ref", "a_ref", "MN"],
                           outlist=["phi0", "w0", "phiN", "Mcmd"], dt=dt)


def loop_at_plant_input(chain, servo, position=True):
    """``L = C_PI (Kv G_yp + G_w0)`` (sampled: times the delay ``z^-1``), from the blocks above."""
    Ts = servo.Ts
    pl = sampled_plant(chain, servo) if Ts > 0 else plant_block(chain, servo)
    kv = servo.Kv if position else 0.0
    row = np.zeros((1, 3))
    row[0, 1] = 1.0
    row[0, 0 if servo.feedback == "motor" else 2] += kv
    q = row * pl[:, 0]                                   # Kv y_p + w0 from Mcmd
    q = ct.ss(q.A, q.B, row @ pl[:, 0].C, row @ pl[:, 0].D, dt=pl.dt)
    kz = servo.Kp / servo.Tn if servo.Tn > 0 else 0.0
    if Ts > 0:
        pi = ct.ss([[1.0]], [[Ts]], [[kz]], [[servo.Kp]], dt=Ts)
        return pi * q * ct.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], dt=Ts)
    return ct.ss([[0.0]], [[1.0]], [[kz]], [[servo.Kp]]) * q
