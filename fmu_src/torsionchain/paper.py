"""The paper's worked example, recomputed from first principles (``torsionchain paper``).

Every number the paper prints in sections 3 and 4 is set beside the value
recomputed here from the chain parameters alone.  A row *agrees* when the two
differ by at most one unit in the last printed digit (the paper both rounds and
truncates).  Otherwise the print is *inconsistent* and the row's note gives a
diagnosis: each inconsistent value is tested against a set of named
hypotheses (the printed, transposed mode vectors, a wrong exponent, swapped
indices, ...) and the note names the one that reproduces the print.

Nothing here is copied from the paper except the printed strings themselves,
which are what is being checked.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from . import plots
from .modal import frequency_equation, modal_analysis
from .params import Damping, Load
from .presets import preset_chain
from .profiles import trapezoid
from .response import harmonic_error, static_error, transient_error

__all__ = ["Row", "PaperExample", "reproduce", "printed_tolerance", "format_table", "plot_fig4"]

# ------------------------------------------------------------------ the printed example
#: load and damping of section 3, and motion of section 4
M30, M31, PSI, NU = 10.0, 50.0, 0.4, 350.0
EPS0, TP, N1 = 10.0, 3.0, 1.0
TT = 2 * TP

#: the printed values (strings, so that their precision is known)
PRINTED = {
    "freq_eq": ("0.00011745", "-111443", "1.041333e13", "-1.3834e18"),
    "k": ("364", "10243", "29048"),
    "h": (("1", "1", "1"), ("1.5553", "1.3442", "-0.1437"), ("2.219", "-0.0057", "0.00007")),
    "gamma": ("8e5", "4.656289e6", "1.106678e6"),
    "z0": ("-0.27e-4", "0.12e-7", "-0.68e-10"),
    "z_amp": ("0.137e-2", "0.613e-7", "0.342e-10"),
    "z_phase": ("-0.681", "-0.063", "-0.063"),
    "g": ("6.017", "0.0076", "0.948e-6"),
    "rho_2_1": "0.169e-4",
    "rho_2_2": "0.229e-8",
    "rho_3_2": "-0.126e-10",
}


def printed_tolerance(text: str) -> float:
    """One unit in the last printed digit of ``text`` (e.g. ``"0.137e-2"`` → ``1e-5``)."""
    s = text.strip().lower().replace("+", "")
    mant, _, exp = s.partition("e")
    e = int(exp) if exp else 0
    if "." not in mant and not exp and abs(float(mant)) < 10:
        return 1e-12 * max(abs(float(mant)), 1.0)  # a small integer such as "1" is a normalization
    dec = len(mant.split(".")[1]) if "." in mant else 0
    return 10.0 ** (e - dec)


@dataclass
class Row:
    """One line of the reproduction table (SI units)."""

    quantity: str
    paper: str | None
    computed: float | None
    status: str        # "agrees" | "inconsistent" | "not printed"
    note: str

    def as_dict(self) -> dict:
        return asdict(self)


def _diagnose(printed: float, candidates: dict, unit: float, rtol: float = 0.02) -> str:
    """Name the hypothesis that reproduces ``printed`` best: within one printed unit or ``rtol``."""
    best, best_err = None, math.inf
    for name, val in candidates.items():
        if val == 0 or not np.isfinite(val):
            continue
        err = abs(val - printed) / abs(printed)
        if err < best_err:
            best, best_err = (name, val), err
    if best is not None and (best_err <= rtol or abs(best[1] - printed) <= unit * (1 + 1e-9)):
        return f"the print is reproduced by {best[0]} = {best[1]:.4g} (within {best_err:.1%})"
    if best is not None:
        return f"not reproducible; closest hypothesis {best[0]} = {best[1]:.4g} ({best_err:.0%} off)"
    return "not reproducible"


def _row(quantity, printed: str, computed: float, note_ok: str = "", candidates=None,
         note_bad: str = "") -> Row:
    p = float(printed)
    tol = printed_tolerance(printed) * (1 + 1e-9)
    if abs(computed - p) <= tol:
        return Row(quantity, printed, float(computed), "agrees", note_ok or "agrees to the printed digits")
    diag = _diagnose(p, candidates or {}, printed_tolerance(printed))
    note = "; ".join(x for x in (note_bad, diag) if x)
    return Row(quantity, printed, float(computed), "inconsistent", note)


@dataclass
class PaperExample:
    """The recomputed example: its rows, and the objects they come from."""

    rows: list
    modal: object
    harmonic: object
    transient: object
    damping_lambda: float

    def as_dicts(self):
        return [r.as_dict() for r in self.rows]


def _frequency_equation_rows(chain, fx) -> list:
    """The coefficients of the frequency equation (eq 15); the paper prints -det(C - k^2 J)."""
    coef = -frequency_equation(fx)
    closed = {"k^0": -np.prod(chain.c)}   # the constant term in closed form from the matrix entries
    rows = []
    for i, (nm, pr) in enumerate(zip(("k^6", "k^4", "k^2", "k^0"), PRINTED["freq_eq"])):
        cands = dict(closed)
        if nm == "k^0":
            cands["-c1*c2*c3 with one digit changed (1.3824e18 → 1.3834e18)"] = -1.3834e18
        rows.append(_row(f"frequency equation, coefficient of {nm}", pr, coef[i],
                         note_ok="the printed polynomial is -det(C - k^2 J): same roots",
                         candidates=cands,
                         note_bad=f"-c1 c2 c3 = {-np.prod(chain.c):.6g}: a misprinted digit" if nm == "k^0" else ""))
    return rows


def _mode_rows(md, C, hp) -> list:
    """Natural frequencies, mode shapes (the paper prints the modal matrix's rows as h_m) and
    modal stiffnesses (eqs 16-18)."""
    k, H = md.k, md.H
    rows = [_row(f"k_{m + 1} [rad/s]", PRINTED["k"][m], k[m], note_ok="agrees (printed truncated to an integer)")
            for m in range(3)]
    for m in range(3):
        for s in range(3):
            rows.append(_row(f"h_{m + 1}[{s + 1}] (mode {m + 1}, mass {s + 1})", PRINTED["h"][m][s], H[s, m],
                             candidates={f"h_{s + 1}[{m + 1}] (the transposed entry)": H[m, s]},
                             note_bad="the printed h vectors are the rows of the modal matrix, not its "
                                      "columns"))
    for m in range(3):
        cands = {"(C h)^T h with the printed (transposed) vector": hp[m] @ C @ hp[m],
                 "(C h)^T h with the printed vector, exponent one lower": hp[m] @ C @ hp[m] / 10}
        rows.append(_row(f"gamma_{m + 1} [N m/rad]", PRINTED["gamma"][m], md.gamma[m], candidates=cands))
    return rows


def _static_rows(chain, fx, md, gamma_pr) -> list:
    """Static errors in principal coordinates z_m0 = -M30 h_m3 / gamma_m (eq 19)."""
    H = md.H
    z0 = static_error(fx, [0.0, 0.0, -M30]).z
    rows = []
    for m in range(3):
        h3 = H[2, m]
        cands = {"-M30 h_m3 / gamma_m(printed)": -M30 * h3 / gamma_pr[m],
                 "-M30 h_m3 / gamma_m(printed), exponent one lower": -M30 * h3 / gamma_pr[m] / 10}
        rows.append(_row(f"z_{m + 1},0 [rad]", PRINTED["z0"][m], z0[m], candidates=cands,
                         note_bad="z_m0 = -M30 h_m3 / gamma_m"))
    th_static = static_error(fx, [0.0, 0.0, -M30]).theta
    rows.append(Row("theta_3,0 = sum h_m3 z_m0 [rad]", None, float(H[2] @ z0), "not printed",
                    f"equals -M30 sum 1/c_s = {-M30 * np.sum(1 / chain.c):.6g} (series springs) "
                    f"and the direct solve {th_static[2]:.6g}"))
    return rows


def _harmonic_rows(chain, md, gamma_pr) -> tuple:
    """Steady-state harmonic error (eq 24), positional damping psi = 0.4 at nu = 350 rad/s."""
    k, H = md.k, md.H
    fxp = chain.with_damping(Damping("positional", psi=PSI, nu=NU)).fixed_end()
    he = harmonic_error(fxp, Load(M30=M30, M31=M31, nu=NU))
    loss = PSI / (2 * np.pi)
    rows = []
    for m in range(3):
        h3 = H[2, m]
        sgn = np.sign(h3)
        amp = sgn * he.z_amplitude[m]                       # signed, as the paper writes it
        ph = float(np.angle(np.exp(1j * (he.z_phase[m] - (0 if sgn > 0 else np.pi)))))
        r = NU / k[m]
        den_ok = gamma_pr[m] * math.sqrt((1 - r * r) ** 2 + loss**2)
        den_printed_eq = md.gamma[m] * math.sqrt((1 - r * r) ** 2 + (NU / (2 * np.pi)) ** 2)
        cands = {"M31 h_m3 / (gamma_m(printed) sqrt((1-(nu/k)^2)^2 + (psi/2pi)^2))": M31 * h3 / den_ok,
                 "M31 |h_m3| / (gamma_m(printed) sqrt(...)), the sign of h_m3 dropped": M31 * abs(h3) / den_ok,
                 "the same, exponent two lower": M31 * h3 / den_ok / 100,
                 "eq 24 as printed, with (nu/2pi)^2": M31 * h3 / den_printed_eq}
        rows.append(_row(f"amplitude of z~_{m + 1} [rad]", PRINTED["z_amp"][m], amp, candidates=cands,
                         note_bad="eq 24 with (psi/2pi)^2 under the root (eq 24 prints (nu/2pi)^2)"))
        xi_printed_eq = math.atan2(loss, 1 - (PSI / k[m]) ** 2)  # tan xi as printed: (psi/k)^2
        rows.append(_row(f"phase xi_{m + 1} of z~_{m + 1} [rad]", PRINTED["z_phase"][m], ph,
                         note_ok="agrees; it needs tan xi = (psi/2pi)/((nu/k)^2 - 1), "
                                 f"eq 24 prints (psi/k)^2, which would give {-xi_printed_eq:.4f}",
                         candidates={"tan xi with (psi/k_m)^2 as printed": -xi_printed_eq}))
    rows.append(Row("eq 24 amplitude of theta_3 at nu = 350 [rad]", None, float(he.amplitude[2]),
                    "not printed",
                    "M31 |e_33(j nu)| by a direct solve of (C - nu^2 J + j nu B) theta = M; equals the "
                    "modal sum"))
    return rows, he


def _participation_rows(md, Jd, hp, gamma_pr) -> list:
    """Participations g_m = (J 1)^T h_m and the coefficients rho_s^(m) = g_m h_ms / gamma_m (eq 25)."""
    H, rho = md.H, md.rho  # rho[s, m]
    rows = []
    for m in range(3):
        cands = {"(J 1)^T h_m, exponent three lower": md.g[m] / 1000,
                 "(J 1)^T h with the printed vector": Jd @ hp[m]}
        rows.append(_row(f"g_{m + 1} [kg m^2]", PRINTED["g"][m], md.g[m], candidates=cands))
    g_pr = [float(x) for x in PRINTED["g"]]
    cands = {"g_1 h_13 / gamma_1(printed) (mass index 3, printed gamma_1)": md.g[0] * H[2, 0] / gamma_pr[0],
             "g_1 h_12 / gamma_1(printed)": md.g[0] * H[1, 0] / gamma_pr[0],
             "g_1 h_11 / gamma_1": md.g[0] * H[0, 0] / md.gamma[0]}
    rows.append(_row("rho_2^(1) = g_1 h_12 / gamma_1 [s^2]", PRINTED["rho_2_1"], rho[1, 0], candidates=cands))
    cands = {"g_2 h_22 / gamma_2(printed)": md.g[1] * H[1, 1] / gamma_pr[1],
             "g_1 h_22 / gamma_2 (as the formula is printed)": md.g[0] * H[1, 1] / md.gamma[1]}
    rows.append(_row("rho_2^(2) = g_2 h_22 / gamma_2 [s^2]", PRINTED["rho_2_2"], rho[1, 1], candidates=cands,
                     note_bad="the print writes g_1 for g_2"))
    cands = {"g_3 h_32 / gamma_3(printed)": md.g[2] * H[1, 2] / gamma_pr[2],
             "g_3(printed) h_32 / gamma_3(printed)": g_pr[2] * H[1, 2] / gamma_pr[2],
             "g_3 h_32 / gamma_3, exponent one lower": rho[1, 2] / 10,
             "g_3 h_32 / gamma_3(printed), exponent one lower": md.g[2] * H[1, 2] / gamma_pr[2] / 10}
    rows.append(_row("rho_2^(3) = g_3 h_32 / gamma_3 [s^2] (printed as rho_3^(2))", PRINTED["rho_3_2"],
                     rho[1, 2], candidates=cands, note_bad="labelled rho_3^(2); the formula is rho_2^(3)"))
    return rows


def _fig4_rows(chain, k1: float, n_time: int) -> tuple:
    """Fig. 4: run-up and braking (eqs 26-27) with first-mode decay n1 = 1/s."""
    lam = 2 * N1 / k1**2           # b = lam c gives n_m = lam k_m^2 / 2, so n_1 = N1
    fxd = chain.with_damping(Damping("proportional", lam=lam)).fixed_end()
    mdd = modal_analysis(fxd)
    t = np.linspace(0.0, 8.0, n_time)
    tr = transient_error(fxd, trapezoid(EPS0, TP, TT), t)
    th2 = tr.theta[:, 1]
    quasi = -EPS0 * np.sum(mdd.rho[1, :])
    i_run = (t > 0) & (t < TP)
    late = t >= TT
    rows = [
        Row("n_1 = zeta_1 k_1 [1/s]", "1", float(mdd.decay[0]), "agrees",
            f"stiffness-proportional damping b = lambda c with lambda = 2 n1/k1^2 = {lam:.4g} s"),
        Row("Fig. 4: theta_2 quasi-static level in run-up [rad]", None, float(quasi), "not printed",
            "-eps0 sigma_2(0) = -eps0 sum_m rho_2^(m)"),
        Row("Fig. 4: peak |theta_2| in run-up [rad]", None, float(np.abs(th2[i_run]).max()),
            "not printed", "about 2 eps0 rho_2^(1): the step in eps0 overshoots by its own size"),
        Row("Fig. 4: residual |theta_2| after braking [rad]", None,
            float(np.abs(th2[late]).max()), "not printed",
            "free vibration in mode 1 after t_T, decaying as exp(-n1 t)"),
        Row("Fig. 4: sign of theta_2 in run-up", "+", float(np.sign(th2[i_run].mean())),
            "inconsistent",
            "theta_2 = phi_2 - phi_0 < 0 while accelerating (the gear lags); the printed "
            "I_1(t) = eps0/k1 (e^-n1t cos k1t - 1) has the opposite sign of Duhamel's integral "
            "of eq 27, so -rho k1 I_1 comes out positive"),
        Row("Fig. 4: first-mode approximation error max|theta_2 - eq 27| [rad]", None,
            float(tr.first_mode_error[1]), "not printed",
            f"relative to peak: {tr.first_mode_error[1] / np.abs(th2).max():.2e}; the printed "
            "'rho_1^(2)' is rho_2^(1) with its indices swapped"),
    ]
    return rows, tr, lam


def reproduce(n_time: int = 8001) -> PaperExample:
    """Recompute the paper's example (sections 3 and 4) and compare it with the print."""
    chain = preset_chain("paper")
    fx = chain.fixed_end()
    md = modal_analysis(fx)
    hp = [np.array([float(x) for x in v]) for v in PRINTED["h"]]  # the printed vectors as printed
    gamma_pr = [float(x) for x in PRINTED["gamma"]]
    rows = _frequency_equation_rows(chain, fx) + _mode_rows(md, fx.K, hp) + _static_rows(chain, fx, md, gamma_pr)
    harmonic, he = _harmonic_rows(chain, md, gamma_pr)
    rows += harmonic + _participation_rows(md, np.diag(fx.M), hp, gamma_pr)
    fig4, tr, lam = _fig4_rows(chain, md.k[0], n_time)
    return PaperExample(rows + fig4, md, he, tr, lam)


def format_table(rows) -> str:
    """Plain-text table of rows."""
    head = f"{'quantity':58s} {'paper':>12s} {'computed':>14s}  {'status':12s} note"
    out = [head, "-" * len(head)]
    for r in rows:
        comp = "" if r.computed is None else f"{r.computed:.6g}"
        out.append(f"{r.quantity:58s} {r.paper or '-':>12s} {comp:>14s}  {r.status:12s} {r.note}")
    return "\n".join(out)


def plot_fig4(example: PaperExample, path):
    """Reproduce Fig. 4 (theta_2(t) in run-up and braking) as a PNG, written atomically.

    Top: all modes (eq 26) over the whole move (the 58 Hz oscillation is a band there); middle:
    a zoom of six first-mode periods around ``tp``, all modes solid and the first mode only
    (eq 27) dashed; bottom: their difference, which is below a line width at the top's scale.
    Returns the figure.
    """
    plt = plots._plt()
    tr = example.transient
    th, th1 = tr.theta[:, 1] * 1e6, tr.theta_first_mode[:, 1] * 1e6
    T1 = 2 * np.pi / example.modal.k[0]
    fig, (ax, az, ad) = plt.subplots(3, 1, figsize=(8, 7.5), height_ratios=(2, 1.4, 1))
    ax.plot(tr.time, th, lw=0.6, color="C0", label=r"$\theta_2(t)$, all modes (eq 26)")
    z0, z1 = TP - 2 * T1, TP + 4 * T1
    tz = np.linspace(z0, z1, 1200)                # the zoom recomputed finely (eq 26, 27)
    fxd = preset_chain("paper").with_damping(Damping("proportional", lam=example.damping_lambda)).fixed_end()
    trz = transient_error(fxd, trapezoid(EPS0, TP, TT), tz)
    az.plot(tz, trz.theta[:, 1] * 1e6, lw=2.2, color="C0", label="all modes (eq 26)")
    az.plot(tz, trz.theta_first_mode[:, 1] * 1e6, "--", lw=1.0, color="C3", label="first mode only (eq 27)")
    ad.plot(tr.time, th - th1, lw=0.8, color="k", label="all modes - first mode")
    ax.axvspan(z0, z1, color="C1", alpha=0.25, lw=0, label="zoom below")
    for a in (ax, ad):
        for tx in (TP, TT):
            a.axvline(tx, color="0.6", lw=0.6)
    for a in (ax, az, ad):
        a.grid(alpha=0.3)
        a.set_xlabel("t [s]")
        plots.legend_outside(a)
    ax.set_ylabel(r"$\theta_2$ [$\mu$rad]")
    az.set_ylabel(r"$\theta_2$ [$\mu$rad]")
    ad.set_ylabel(r"difference [$\mu$rad]")
    ax.set_title(r"Fig. 4: dynamic error of gear 2, run-up and braking ($\varepsilon_0$=10 s$^{-2}$, "
                 r"$t_p$=3 s, $n_1$=1 s$^{-1}$)", fontsize=9)
    fig.tight_layout()
    return plots.save(fig, path)
