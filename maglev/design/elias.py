"""Elias et al. (2016): robust TS fuzzy state feedback by LMIs (Theorems 2.1 and 2.2), paper check.

For every mass vertex ``k`` and every rule pair ``i <= j`` (eq. 3, 4)::

    [ a11              -(E_ik + E_jk)/2   X (C_i + C_j)'/2 ]
    [ *                 γ I                0               ]  >= 0,      X > 0  (Thm 2.1)
    [ *                 *                  I               ]             X > σ I,  [β I  M_j; *  I] > 0  (Thm 2.2)

    a11 = -1/2 (X A_ik' - M_j' B_ik' + A_ik X - B_ik M_j + X A_jk' - M_i' B_jk' + A_jk X - B_jk M_i)

and the gains ``K_j = M_j X^-1``. By two Schur complements (``i = j``) the block says
``(A - BK) X + X (A - BK)' + X C'C X + E E'/γ <= 0``, the bounded-real inequality with ``P = X^-1``:
the L2 gain from ``w`` to ``y = C x`` is at most ``sqrt(γ)`` (γ sits where the bounded-real lemma has
γ^2; the report states both). Theorem 2.2 bounds the gains: ``M_j M_j' < β`` and ``X > σ I`` give
``K_j K_j' < β / σ^2``.

The problem is built once per shape with ``cp.Parameter`` for the local models, γ, β, σ (DPP), so a
re-design after a parameter change (mass range, γ, ...) only re-solves (milliseconds); the solver is
Clarabel. A feasibility problem has no unique solution: our gains are one point of the feasible set
and are not expected to equal Table 1; the paper check therefore compares what is determined (the
local-model numbers of section 4) and checks the printed gains against the theorems' conditions
(stability of every local closed loop over the mass range, certified attenuation with the printed
gains fixed, gain bound).
"""

from __future__ import annotations

import math
import time

import control as ct
import cvxpy as cp
import numpy as np

from maglev.design import loop
from maglev.design.lqr import elias_model
from maglev.design.report import DesignReport, PaperEntry, pt_number
from maglev.elias import N_RULES, PRINTED_GAINS, EliasParams, TSModel, eq11, ts_model
from maglev.memo import Memo

SOURCE = "Elias et al. (2016)"
EPS = 1e-6  #: margin that turns the strict inequalities into >= (X > 0, the Theorem 2.2 block)

# the LMI problems, built once per shape (cvxpy parametrizes gamma, beta, sigma and the model)
_PROBLEMS: Memo = Memo(16)


def output_matrix(kind: str) -> np.ndarray:
    """Performance output ``y = C x``: ``[1 0]`` (position, the default) or ``I`` (whole state)."""
    return np.array([[1.0, 0.0]]) if kind == "position" else np.eye(2)


class _LMI:
    """The cvxpy problem of Theorem 2.1 / 2.2 for a given shape, with parameters for all data."""

    def __init__(self, theorem: str, n_vert: int, ny: int, minimize_gamma: bool):
        n, r = 2, N_RULES
        self.A = [[cp.Parameter((n, n)) for _ in range(r)] for _ in range(n_vert)]
        self.B = [[cp.Parameter((n, 1)) for _ in range(r)] for _ in range(n_vert)]
        self.E = [[cp.Parameter((n, 1)) for _ in range(r)] for _ in range(n_vert)]
        self.C = cp.Parameter((ny, n))
        self.X = cp.Variable((n, n), symmetric=True)
        self.M = [cp.Variable((1, n)) for _ in range(r)]
        self.gamma = cp.Variable(nonneg=True) if minimize_gamma else cp.Parameter(nonneg=True)
        self.beta = cp.Parameter(pos=True)
        self.sigma = cp.Parameter(nonneg=True)
        X, M = self.X, self.M
        cons = [X >> (self.sigma + EPS) * np.eye(n) if theorem == "2.2" else X >> EPS * np.eye(n)]
        for k in range(n_vert):
            for i in range(r):
                for j in range(i, r):
                    Ai, Aj, Bi, Bj = self.A[k][i], self.A[k][j], self.B[k][i], self.B[k][j]
                    Z = Ai @ X - Bi @ M[j] + Aj @ X - Bj @ M[i]
                    a11 = -0.5 * (Z + Z.T)
                    e = -0.5 * (self.E[k][i] + self.E[k][j])
                    xc = X @ self.C.T
                    blk = cp.bmat([[a11, e, xc],
                                   [e.T, cp.reshape(self.gamma, (1, 1), order="C"), np.zeros((1, ny))],
                                   [xc.T, np.zeros((ny, 1)), np.eye(ny)]])
                    cons.append(0.5 * (blk + blk.T) >> 0)
        if theorem == "2.2":
            for j in range(r):
                blk = cp.bmat([[cp.reshape(self.beta, (1, 1), order="C"), M[j]], [M[j].T, np.eye(n)]])
                cons.append(0.5 * (blk + blk.T) >> EPS * np.eye(n + 1))
        obj = cp.Minimize(self.gamma) if minimize_gamma else cp.Minimize(0)
        self.problem = cp.Problem(obj, cons)

    def solve(self, model: TSModel, C, gamma, beta, sigma):
        for k in range(len(model.masses)):
            for r in range(N_RULES):
                self.A[k][r].value = model.A[k, r]
                self.B[k][r].value = model.B[k, r]
                self.E[k][r].value = model.E[k, r]
        self.C.value = C
        if isinstance(self.gamma, cp.Parameter):
            self.gamma.value = gamma
        self.beta.value = beta
        self.sigma.value = sigma
        try:
            self.problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError as exc:  # numerical trouble is reported, not raised
            return "solver_error: " + str(exc).splitlines()[0]
        return self.problem.status


def solve_lmi(model: TSModel, theorem: str = "2.2", gamma: float = 0.7071, beta: float = 200.0, sigma: float = 0.2,
              output: str = "position", minimize_gamma: bool = False) -> dict:
    """Solve Theorem 2.1 or 2.2 for the TS model; never raises on an infeasible problem.

    Returns
    -------
    dict
        ``feasible`` (bool), ``status`` (cvxpy's), ``K`` (8 x 2 gains, rule order of
        :mod:`maglev.elias`, ``nan`` if infeasible), ``X``, ``gamma`` (the LMI's γ: given, or the
        minimum when ``minimize_gamma``), ``l2_gain_bound = sqrt(γ)``, ``solve_time`` [s] and
        ``message`` (what to relax when infeasible).
    """
    C = output_matrix(output)
    key = (theorem, len(model.masses), C.shape[0], minimize_gamma)
    lmi = _PROBLEMS.get(key, lambda: _LMI(theorem, len(model.masses), C.shape[0], minimize_gamma))
    t0 = time.perf_counter()
    status = lmi.solve(model, C, gamma, beta, sigma)
    dt = time.perf_counter() - t0
    feasible = status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and lmi.X.value is not None
    out = {"theorem": theorem, "status": status, "feasible": bool(feasible), "solve_time": dt}
    if feasible:
        X = lmi.X.value
        K = np.array([(Mj.value @ np.linalg.inv(X)).ravel() for Mj in lmi.M])
        g = float(lmi.gamma.value)
        out.update(K=K, X=X, gamma=g, l2_gain_bound=math.sqrt(max(g, 0.0)), message="")
        if status == cp.OPTIMAL_INACCURATE:
            out["message"] = "solver reports an inaccurate solution; check the local closed loops"
            out["message_pt"] = "o solver diz que a solução é imprecisa; confira as malhas fechadas locais"
    else:
        out.update(K=np.full((N_RULES, 2), math.nan), X=None, gamma=gamma, l2_gain_bound=math.nan)
        what = (f"Theorem {theorem} LMIs are infeasible (solver status '{status}') for γ = {gamma:g}"
                + (f", β = {beta:g}, σ = {sigma:g} (gain bound |K| < sqrt(β)/σ = {math.sqrt(beta) / sigma:.4g})" if theorem == "2.2" else "")
                + f", masses {model.masses[0]:g}..{model.masses[-1]:g} kg, y in [{model.x1_lo + model.params.y0:g}, "
                  f"{model.x1_hi + model.params.y0:g}] m. Relax: raise fuzzy.gamma (weaker attenuation)")
        if theorem == "2.2":
            what += ", raise fuzzy.beta or lower fuzzy.sigma (larger gains allowed)"
        what += ", narrow the mass range (fuzzy.mass_min/mass_max) or the sector range (fuzzy.y_lo/y_hi)"
        out["message"] = what
        n = pt_number
        pt = (f"as LMIs do Teorema {theorem} são infactíveis (situação do solver '{status}') para γ = {n(gamma, 'g')}"
              + (f", β = {n(beta, 'g')}, σ = {n(sigma, 'g')} (limite de ganho |K| < sqrt(β)/σ = "
                 f"{n(math.sqrt(beta) / sigma, '.4g')})" if theorem == "2.2" else "")
              + f", massas {n(model.masses[0], 'g')}..{n(model.masses[-1], 'g')} kg, y em [{n(model.x1_lo + model.params.y0, 'g')}; "
                f"{n(model.x1_hi + model.params.y0, 'g')}] m. Relaxe: aumente fuzzy.gamma (atenuação mais fraca)")
        if theorem == "2.2":
            pt += ", aumente fuzzy.beta ou diminua fuzzy.sigma (ganhos maiores permitidos)"
        out["message_pt"] = pt + ", estreite a faixa de massas (fuzzy.mass_min/mass_max) ou a de setores (fuzzy.y_lo/y_hi)"
    return out


class _Certify:
    """Eq. 3 with the gains fixed: LMIs in (X, γ); parameters ``F_kij = A_ik - B_ik K_j`` keep it DPP."""

    def __init__(self, n_vert: int, ny: int):
        r = N_RULES
        self.F = [[[cp.Parameter((2, 2)) for _ in range(r)] for _ in range(r)] for _ in range(n_vert)]
        self.E = [[cp.Parameter((2, 1)) for _ in range(r)] for _ in range(n_vert)]
        self.C = cp.Parameter((ny, 2))
        self.X = cp.Variable((2, 2), symmetric=True)
        self.gamma = cp.Variable(nonneg=True)
        X = self.X
        cons = [X >> EPS * np.eye(2), X << 1e6 * np.eye(2)]
        for k in range(n_vert):
            for i in range(r):
                for j in range(i, r):
                    Z = self.F[k][i][j] @ X + self.F[k][j][i] @ X
                    e = -0.5 * (self.E[k][i] + self.E[k][j])
                    xc = X @ self.C.T
                    blk = cp.bmat([[-0.5 * (Z + Z.T), e, xc],
                                   [e.T, cp.reshape(self.gamma, (1, 1), order="C"), np.zeros((1, ny))],
                                   [xc.T, np.zeros((ny, 1)), np.eye(ny)]])
                    cons.append(0.5 * (blk + blk.T) >> 0)
        self.problem = cp.Problem(cp.Minimize(self.gamma), cons)


def certified_gamma(model: TSModel, K: np.ndarray, output: str = "position") -> float:
    """Smallest γ for which the block of eq. 3 holds with the gains ``K`` fixed (``M_j = K_j X``).

    With K fixed the conditions are LMIs in ``(X, γ)``; this certifies a given gain set (e.g. the
    printed Table 1) against the theorem. Returns ``inf`` if no X exists (the fuzzy loop is then not
    proven stable by a common quadratic Lyapunov function). The problem is built once and re-solved.
    """
    C = output_matrix(output)
    key = ("certify", len(model.masses), C.shape[0])
    cert = _PROBLEMS.get(key, lambda: _Certify(len(model.masses), C.shape[0]))
    for k in range(len(model.masses)):
        for i in range(N_RULES):
            cert.E[k][i].value = model.E[k, i]
            for j in range(N_RULES):
                cert.F[k][i][j].value = model.A[k, i] - model.B[k, i] @ K[j:j + 1]
    cert.C.value = C
    try:
        cert.problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return math.inf
    if cert.problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return math.inf
    return float(cert.gamma.value)


def local_stability(model: TSModel, K: np.ndarray, m_lo: float, m_hi: float, n_mass: int = 25) -> dict:
    """Eigenvalues of every local closed loop ``A_r(m) - B_r(m) K_r`` over a mass grid in ``[m_lo, m_hi]``.

    Returns ``stable`` (all ``Re < 0``), ``max_real`` [1/s] (the least stable eigenvalue's real part),
    ``worst`` (rule, mass) and ``poles`` (per rule, at the grid's ends and middle).
    """
    worst = (-1, math.nan)
    max_re = -math.inf
    poles = {}
    for m in np.linspace(m_lo, m_hi, n_mass):
        for r in range(N_RULES):
            A, B, _ = model.local(r, m)
            ev = np.linalg.eigvals(A - B @ K[r:r + 1])
            if ev.real.max() > max_re:
                max_re, worst = float(ev.real.max()), (r, float(m))
    for r in range(N_RULES):
        poles[f"K{r + 1}"] = [list(np.linalg.eigvals(model.local(r, m)[0] - model.local(r, m)[1] @ K[r:r + 1]))
                              for m in (m_lo, 0.5 * (m_lo + m_hi), m_hi)]
    return {"stable": bool(max_re < 0), "max_real": max_re, "worst": worst, "poles": poles}


def hinf_local(model: TSModel, K: np.ndarray, m: float, output: str = "position") -> float:
    """Largest H-infinity norm (frequency sweep) from w to y over the local closed loops at mass ``m``."""
    C = output_matrix(output)
    w = np.concatenate([[0.0], np.logspace(-2, 4, 600)])
    worst = 0.0
    for r in range(N_RULES):
        A, B, E = model.local(r, m)
        Acl = A - B @ K[r:r + 1]
        if np.linalg.eigvals(Acl).real.max() >= 0:
            return math.inf
        for wk in w:
            G = C @ np.linalg.solve(1j * wk * np.eye(2) - Acl, E)
            worst = max(worst, float(np.linalg.norm(G, 2)))
    return worst


def model_from_config(cfg) -> TSModel:
    fz = cfg.fuzzy
    p = EliasParams.from_config(cfg.plant)
    return ts_model(p, masses=(fz.mass_min, fz.mass_max), y_lo=fz.y_lo, y_hi=fz.y_hi)


def design_elias(cfg) -> DesignReport:
    """Design report of the ``ts_fuzzy`` architecture for a :class:`~maglev.config.Config`.

    Gains K1..K8 [A^2/m, A^2 s/m] (ours from the selected theorem, and the printed Table 1 when
    ``fuzzy.gains = "printed"``), attained attenuation, local closed-loop poles over the mass range,
    the gain size of both theorems, the paper check, and whether the design is realizable.
    """
    fz = cfg.fuzzy
    rep = DesignReport(architecture="ts_fuzzy")
    model = model_from_config(cfg)
    rep.gains["rules"] = [{"z1": z[0], "z2": z[1], "z3": z[2]} for z in (model.rule_premises(r) for r in range(N_RULES))]
    rep.gains["premise_min"], rep.gains["premise_max"] = model.zmin, model.zmax
    res = {th: solve_lmi(model, th, fz.gamma, fz.beta, fz.sigma, fz.output) for th in ("2.1", "2.2")}
    sel = res[fz.theorem]
    for th, rr in res.items():
        rep.gains[f"theorem_{th}"] = {"feasible": rr["feasible"], "K": rr["K"], "gamma": rr["gamma"],
                                      "l2_gain_bound": rr["l2_gain_bound"], "status": rr["status"],
                                      "max_gain_norm": float(np.max(np.linalg.norm(rr["K"], axis=1))) if rr["feasible"] else math.nan}
        if not rr["feasible"] and th == fz.theorem:
            rep.realizable = False
            rep.problem(rr["message"], rr.get("message_pt") or rr["message"])
        elif not rr["feasible"]:
            rep.notes.append(rr["message"])
    if res["2.1"]["feasible"] and res["2.2"]["feasible"]:
        n21 = np.abs(res["2.1"]["K"]).max()
        n22 = np.abs(res["2.2"]["K"]).max()
        rep.figures["gain_size"] = {"theorem_2.1_max_abs": float(n21), "theorem_2.2_max_abs": float(n22),
                                    "ratio": float(n21 / n22), "theorem_2.2_smaller": bool(n22 < n21),
                                    "bound_2.2": math.sqrt(fz.beta) / fz.sigma}
    K = PRINTED_GAINS[fz.theorem] if fz.gains == "printed" else sel["K"]
    rep.gains["K"] = K
    rep.gains["source"] = f"Table 1, Theorem {fz.theorem}" if fz.gains == "printed" else f"our LMI, Theorem {fz.theorem}"
    if np.all(np.isfinite(K)):
        st = local_stability(model, K, fz.mass_min, fz.mass_max)
        rep.poles.update({k: v for k, v in st["poles"].items()})
        rep.figures["local_stability"] = {"stable": st["stable"], "max_real": st["max_real"],
                                          "worst_rule": st["worst"][0] + 1, "worst_mass": st["worst"][1]}
        if not st["stable"]:
            rep.realizable = False
            rule, mass = st["worst"][0] + 1, st["worst"][1]
            rep.problem(f"local closed loop of rule {rule} is unstable at m = {mass:.4g} kg",
                        f"a malha fechada local da regra {rule} é instável em m = {pt_number(mass, '.4g')} kg")
        rep.figures["hinf_local_at_plant_mass"] = hinf_local(model, K, cfg.plant.mass, fz.output)
        # the loop at the operating point x1 = 0 (gains blended by h_r(0)) for the plant mass
        A0, B0, _E0 = eq11(0.0, cfg.plant.mass, model.params)
        K0 = (model.memberships(0.0) @ K)[None, :]
        Ew = np.array([[0.0], [1.0 / cfg.plant.mass]])  # a force on the ball that the controller does not know
        cl = ct.ss(A0 - B0 @ K0, Ew, np.array([[1.0, 0.0]]), 0)
        rep.gains["K_at_x1_0"] = K0.ravel()
        rep.poles["at_operating_point"] = list(loop.closed_loop_poles(cl))
        rep.figures["force_step_at_operating_point"] = loop.step_figures(cl)
        bd = loop.bode_data(loop.input_loop(A0, B0, K0), np.logspace(-1, 3, 200))
        rep.figures["input_loop_bode"] = bd
        g_att = certified_gamma(model, K, fz.output)
        rep.figures["gamma_attained"] = g_att  # smallest γ of eq. 3 with these gains fixed
        rep.figures["l2_gain_bound"] = math.sqrt(g_att) if math.isfinite(g_att) else math.inf
    rep.notes.append("γ enters the LMI where the bounded-real lemma has γ^2: the certified L2 gain w -> y is sqrt(γ)")
    rep.notes.append("performance output y = C x with " + ("C = [1 0] (position)" if fz.output == "position" else "C = I"))
    if _is_paper_spec(cfg):
        rep.paper_check = paper_check(model)
    else:
        rep.notes.append("paper check skipped: the configuration is not the source's specification")
    return rep


def _is_paper_spec(cfg) -> bool:
    p, f = cfg.plant, cfg.fuzzy
    return (p.g, p.friction, p.lam, p.mu, p.y0, f.mass_min, f.mass_max, f.y_lo, f.y_hi) == \
        (9.8, 0.001, 0.46, 2.0, 0.04, 0.0226, 0.05, 0.0, 0.15)


def paper_check(model: TSModel) -> list[PaperEntry]:
    """The section-4 local-model numbers beside ours, and the printed gains against the theorems."""
    E: list[PaperEntry] = []
    p = model.params
    lam_mu_2 = p.lam * p.mu / 2.0
    E.append(PaperEntry.check(("A_{1..4}[2,1] = max z1", "A_{1..4}[2,1] = máx z1"),
                              "40.7680", model.zmax[0], "1/s^2", "section 4"))
    E.append(PaperEntry.check(("A_{5..8}[2,1] = min z1", "A_{5..8}[2,1] = mín z1"),
                              "27.6024", model.zmin[0], "1/s^2", "section 4"))
    E.append(PaperEntry.check(("B_{1,2,5,6}[2] * m = -λμ/2 min z2", "B_{1,2,5,6}[2] * m = -λμ/2 mín z2"),
                              "-0.2722", -lam_mu_2 * model.zmin[1], "A^-2 m/s^2 kg", "section 4"))
    E.append(PaperEntry.check(("B_{3,4,7,8}[2] * m = -λμ/2 max z2", "B_{3,4,7,8}[2] * m = -λμ/2 máx z2"),
                              "-0.46", -lam_mu_2 * model.zmax[1], "A^-2 m/s^2 kg", "section 4"))
    E.append(PaperEntry.check(("E_{1,3,5,7}[2] * m = max z3", "E_{1,3,5,7}[2] * m = máx z3"),
                              "0.3098", model.zmax[2], "1", "section 4"))
    E.append(PaperEntry.check(("E_{2,4,6,8}[2] * m = min z3", "E_{2,4,6,8}[2] * m = mín z3"),
                              "-0.1664", model.zmin[2], "1", "section 4"))
    E.append(PaperEntry.check("A[2,2] * m = -k", "-0.001", -p.friction, "N s/m", "section 4"))
    for th in ("2.1", "2.2"):
        Kp = PRINTED_GAINS[th]
        st = local_stability(model, Kp, model.masses[0], model.masses[-1])
        g = certified_gamma(model, Kp)
        ok = math.isfinite(g) and g <= 0.7071 * (1 + 1e-3)
        gs, ms = f"{g:.4g}", f"{st['max_real']:.4g}"
        if ok:
            note = ("a condition, not a printed number: 0.7071 is the specified γ, the value is the smallest γ eq. 3 admits"
                    " with the printed gains fixed; agrees = the printed gains meet the specification",
                    "uma condição, não um número impresso: 0,7071 é o γ especificado, o valor é o menor γ que a eq. 3"
                    " admite com os ganhos impressos fixos; confere = os ganhos impressos cumprem a especificação")
        else:
            finite = math.isfinite(g)
            note = (f"with the printed gains fixed, the smallest γ satisfying eq. 3 over both mass vertices is {gs}"
                    + ("" if finite else " (no common Lyapunov matrix exists)")
                    + f"; every local closed loop is {'stable' if st['stable'] else 'NOT stable'} over the mass range"
                      f" (least stable eigenvalue {ms} 1/s). The printed gains do not certify γ = 0.7071; they may be"
                      " rounded or come from a different C or γ placement",
                    f"com os ganhos impressos fixos, o menor γ que satisfaz a eq. 3 nos dois vértices de massa é"
                    f" {gs.replace('.', ',')}" + ("" if finite else " (não existe matriz de Lyapunov comum)")
                    + f"; cada malha fechada local é {'estável' if st['stable'] else 'NÃO estável'} na faixa de massa"
                      f" (autovalor menos estável {ms.replace('.', ',')} 1/s). Os ganhos impressos não certificam"
                      " γ = 0,7071; podem estar arredondados ou vir de outro C ou outra posição de γ")
        E.append(PaperEntry.make((f"Table 1 (Theorem {th}): γ certified by eq. 3 with the printed gains",
                                  f"Tabela 1 (Teorema {th}): γ certificado pela eq. 3 com os ganhos impressos"),
                                 "0.7071", g, bool(ok), where="Table 1, eq. 3", note=note))
        if th == "2.2":
            kk = float(np.max(np.sum(Kp ** 2, axis=1)))
            over = kk >= 5000.0
            E.append(PaperEntry.make(("Table 1 (Theorem 2.2): max K K' < β/σ^2", "Tabela 1 (Teorema 2.2): max K K' < β/σ^2"),
                                     "5000", kk, not over, where="Theorem 2.2",
                                     note=("a condition: 5000 = β/σ^2 from the specified β = 200, σ = 0.2; the value is"
                                           " the largest K_r K_r' of Table 1" + ("; the printed gains exceed the bound"
                                                                                 if over else ""),
                                           "uma condição: 5000 = β/σ^2 dos β = 200, σ = 0,2 especificados; o valor é o"
                                           " maior K_r K_r' da Tabela 1" + ("; os ganhos impressos passam do limite"
                                                                            if over else ""))))
    return E


# ------------------------------------------------------------------------------------------
# For the worksheet's primer and its linear baseline: the LMI's gamma, the theorems' gains side by side
# ------------------------------------------------------------------------------------------
def lmi_gamma_for_l2_gain(l2_gain: float) -> float:
    """The γ to write into LMI (3) as printed so that it certifies the L2 gain ``l2_gain`` of eq. (2).

    LMI (3) has γ where the bounded-real lemma has γ^2 (module docstring): it certifies ``sqrt(γ)``,
    so eq. (2)'s 0.7071 needs γ = 0.5 in the LMI.
    """
    if not l2_gain > 0:
        raise ValueError(f"the L2 gain bound must be > 0 (got {l2_gain!r})")
    return float(l2_gain) ** 2


def component_ratio(K_big: np.ndarray, K_small: np.ndarray) -> float:
    """Largest ``|K_big[r, c]| / |K_small[r, c]|`` over the 16 gain components (the paper's "dez vezes
    menor" is such a component ratio: Table 1's K5 k1, 228.7529 / 21.1117 = 10.84)."""
    return float(np.max(np.abs(np.asarray(K_big)) / np.abs(np.asarray(K_small))))


def single_gain_baseline(cfg) -> dict:
    """One linear state feedback at the operating point: pole placement on eq. 11 linearized at
    ``x1 = 0`` for the plant mass, with the poles the design panel shows for the PDC loop there.

    For two states and one input the placement is unique, so the gain is ``K(0) = sum_r h_r(0) K_r``,
    the PDC's own blend at ``x1 = 0`` (the design report's ``K_at_x1_0``). Returns ``K`` (1 x 2),
    ``poles`` and ``gamma_certified``: the smallest γ of LMI (3) with ``K_j = K`` for all eight rules
    over both mass vertices (``inf`` if no common X exists).
    """
    rep = design_elias(cfg)
    poles = np.asarray(rep.poles["at_operating_point"], dtype=complex)
    A, B, _C = elias_model(cfg.plant)
    K = np.atleast_2d(np.asarray(ct.place(A, B, poles), dtype=float))
    model = model_from_config(cfg)
    return {"K": K, "poles": poles, "gamma_certified": certified_gamma(model, np.tile(K, (N_RULES, 1)), cfg.fuzzy.output)}
