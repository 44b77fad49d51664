#!/usr/bin/env python3
"""Independent cross-check of cuspidal's time-optimal OCP with CasADi + Ipopt (the paper's stack).

Optional, never needed to build or test the crate. Setup (once):

    python3 -m venv /tmp/cvenv && /tmp/cvenv/bin/pip install casadi

Usage:

    cargo run --release -- plan pair nonorth3r --q0 0,-1,1 --qT 0.5,-0.8,1.3 --export /tmp/p.json
    /tmp/cvenv/bin/python experiments/casadi_reference.py /tmp/p.json [--json]

The export (``plan pair --export``) holds the robot model in the canonical chain
``T(q) = base * P_1 * Rz(th_1) * ... * P_n * Rz(th_n) * flange * tool`` (``th_i = sign_i q_i +
offset_i``), the limits, the OCP settings (N, k_j, eps, interior points, h bounds), the boundary
configurations, the sign ``s = sign(det(D J(q0)))`` and our initial guess. This script rebuilds
the kinematics (geometric Jacobian at the tool point, ``det(D J)``) and the inverse dynamics
(world-frame recursive Newton-Euler, viscous + tanh-smoothed Coulomb friction) symbolically,
solves the same transcription with Ipopt (exact Hessian from CasADi's AD) from the same initial
guess, and prints T*, the iteration count and the solve time next to ours.

Transcription (identical rows and scaling to src/ocp/transcription.rs, except that the interval
length is one variable h instead of N linked copies, which is the same NLP):
  min  sum_k h (1 + k_j |u_k|^2)
  s.t. x_{k+1} = F(x_k, u_k, h)              (exact triple integrator, rows scaled by 1, 1/qd_max, 1/qdd_max)
       -1 <= tau_i(x_k) / tau_max_i <= 1      (interior nodes k = 1..N-1)
       s det(D J(q_k)) - eps >= 0             (interior nodes and m interior points per interval)
       bounds on q (non-continuous joints), qd, qdd at the nodes, u, h in [h_min, h_max]
       x_0 = [q0, 0, 0], x_N = [qT, 0, 0].
"""

import argparse
import json
import sys
import time

import casadi as ca
import numpy as np


def mat(a):
    return ca.DM(np.array(a, dtype=float))


def rot_z(th):
    c, s = ca.cos(th), ca.sin(th)
    r = ca.SX.zeros(3, 3)
    r[0, 0], r[0, 1], r[1, 0], r[1, 1], r[2, 2] = c, -s, s, c, 1
    return r


class Model:
    """Symbolic kinematics and dynamics of the exported robot."""

    def __init__(self, rob):
        self.rob = rob
        self.n = len(rob["joints"])
        self.task = rob["task"]
        self.L = rob["char_length"]
        self.g = np.array(rob["gravity"], dtype=float)

    @staticmethod
    def split(m):
        m = np.array(m, dtype=float)
        return ca.DM(m[:3, :3]), ca.DM(m[:3, 3])

    def chain(self, q):
        """World joint frames (after the rotation) and signed axes."""
        R, p = self.split(self.rob["base"])
        R, p = ca.SX(R), ca.SX(p)
        frames = []
        for i, j in enumerate(self.rob["joints"]):
            Rp, pp = self.split(j["pre"])
            p = p + R @ pp
            R = R @ Rp
            R = R @ rot_z(j["sign"] * q[i] + j["offset"])
            frames.append((R, p, R[:, 2] * j["sign"]))
        Rf, pf = self.split(self.rob["flange"])
        Rt, pt = self.split(self.rob["tool"])
        p_tool = p + R @ (pf + Rf @ pt)
        return frames, p_tool

    def scaled_det(self, q):
        frames, pt = self.chain(q)
        cols = []
        for (_, o, w) in frames:
            v = ca.cross(w, pt - o)
            cols.append(ca.vertcat(v, w))
        J = ca.horzcat(*cols)
        if self.task == "position":
            return ca.det(J[:3, :3])
        return ca.det(J) / self.L ** 3

    def tau(self, q, qd, qdd):
        """World-frame RNEA (Featherstone spatial algebra, motion [w; v_O], force [n_O; f])."""
        frames, _ = self.chain(q)
        n = self.n

        def cross_m(m, x):
            w, v = m[:3], m[3:]
            return ca.vertcat(ca.cross(w, x[:3]), ca.cross(w, x[3:]) + ca.cross(v, x[:3]))

        def cross_f(m, f):
            w, v = m[:3], m[3:]
            return ca.vertcat(ca.cross(w, f[:3]) + ca.cross(v, f[3:]), ca.cross(w, f[3:]))

        S, Y = [], []
        for i, j in enumerate(self.rob["joints"]):
            R, p, z = frames[i]
            S.append(ca.vertcat(z, ca.cross(p, z)))
            Rl, pl = self.split(j["link_frame"])
            Rw = R @ Rl
            com = R @ (Rl @ mat(j["com"]) + pl) + p
            I = Rw @ mat(j["inertia"]) @ Rw.T
            Y.append((j["mass"], com, I))

        def apply(body, m):
            mass, c, I = body
            w = m[:3]
            vc = (m[3:] + ca.cross(w, c)) * mass
            return ca.vertcat(I @ w + ca.cross(c, vc), vc)

        v = ca.SX.zeros(6)
        a = ca.vertcat(ca.SX.zeros(3), -mat(self.g))
        f = []
        for i in range(n):
            a = a + S[i] * qdd[i]
            psi = cross_m(v, S[i])
            v = v + S[i] * qd[i]
            a = a + psi * qd[i]
            f.append(apply(Y[i], a) + cross_f(v, apply(Y[i], v)))
        tau = [None] * n
        tot = ca.SX.zeros(6)
        for i in reversed(range(n)):
            tot = tot + f[i]
            tau[i] = ca.dot(S[i], tot)
        for i, j in enumerate(self.rob["joints"]):
            t = j["viscous"] * qd[i]
            if j["coulomb"] != 0.0:
                if j["smoothing"] > 0:
                    t = t + j["coulomb"] * ca.tanh(qd[i] / j["smoothing"])
                else:
                    t = t + j["coulomb"] * ca.sign(qd[i])
            tau[i] = tau[i] + t
        return ca.vertcat(*tau)


def solve(prob, ipopt_opts=None, verbose=False):
    rob = prob["robot"]
    md = Model(rob)
    n = md.n
    N = prob["nodes"]
    m_int = prob["interior_points"]
    eps, kj, sgn = prob["eps"], prob["k_jerk"], prob["sign"]
    J = rob["joints"]
    qd_max = np.array([j["qd_max"] for j in J])
    qdd_max = np.array([j["qdd_max"] for j in J])
    jerk_max = np.array([j["jerk_max"] for j in J])
    tau_max = np.array([j["tau_max"] for j in J])
    q_lo = np.array([-np.inf if j["continuous"] else j["q_min"] for j in J])
    q_hi = np.array([np.inf if j["continuous"] else j["q_max"] for j in J])
    dyn_scale = np.concatenate([np.ones(n), 1.0 / qd_max, 1.0 / qdd_max])

    # symbolic building blocks (SX, evaluated through casadi Functions)
    qs, qds, qdds = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    f_det = ca.Function("det", [qs], [md.scaled_det(qs)])
    f_tau = ca.Function("tau", [qs, qds, qdds], [md.tau(qs, qds, qdds)])
    xs, us, hs = ca.SX.sym("x", 3 * n), ca.SX.sym("u", n), ca.SX.sym("h")

    def prop(x, u, t):
        q, qd, qdd = x[:n], x[n:2 * n], x[2 * n:]
        return ca.vertcat(q + t * qd + t ** 2 / 2 * qdd + t ** 3 / 6 * u, qd + t * qdd + t ** 2 / 2 * u, qdd + t * u)

    f_prop = ca.Function("F", [xs, us, hs], [prop(xs, us, hs)])
    sing_int = [sgn * f_det(prop(xs, us, (jp / (m_int + 1)) * hs)[:n]) - eps for jp in range(1, m_int + 1)]
    f_sing_int = ca.Function("sing_int", [xs, us, hs], [ca.vertcat(*sing_int) if sing_int else ca.SX.zeros(0)])

    X = [None] * (N + 1)
    X[0] = ca.DM(np.concatenate([prob["q0"], np.zeros(2 * n)]))
    X[N] = ca.DM(np.concatenate([prob["qT"], np.zeros(2 * n)]))
    w, w0, lbw, ubw = [], [], [], []
    gx = prob["guess"]
    for k in range(1, N):
        X[k] = ca.MX.sym(f"x{k}", 3 * n)
        w.append(X[k])
        w0 += list(gx["x"][k])
        lbw += list(q_lo) + list(-qd_max) + list(-qdd_max)
        ubw += list(q_hi) + list(qd_max) + list(qdd_max)
    U = []
    for k in range(N):
        U.append(ca.MX.sym(f"u{k}", n))
        w.append(U[k])
        w0 += list(gx["u"][k])
        lbw += list(-jerk_max)
        ubw += list(jerk_max)
    h = ca.MX.sym("h")
    w.append(h)
    w0.append(gx["h"])
    lbw.append(prob["h_min"])
    ubw.append(prob["h_max"])

    g, lbg, ubg = [], [], []
    obj = 0
    for k in range(N):
        obj = obj + h * (1 + kj * ca.sumsqr(U[k]))
        g.append(dyn_scale * (X[k + 1] - f_prop(X[k], U[k], h)))
        lbg += [0.0] * (3 * n)
        ubg += [0.0] * (3 * n)
    for k in range(1, N):
        g.append(f_tau(X[k][:n], X[k][n:2 * n], X[k][2 * n:]) / tau_max)
        lbg += [-1.0] * n
        ubg += [1.0] * n
    for k in range(1, N):
        g.append(sgn * f_det(X[k][:n]) - eps)
        lbg.append(0.0)
        ubg.append(np.inf)
    if m_int > 0:
        for k in range(N):
            g.append(f_sing_int(X[k], U[k], h))
            lbg += [0.0] * m_int
            ubg += [np.inf] * m_int

    nlp = {"x": ca.vertcat(*w), "f": obj, "g": ca.vertcat(*g)}
    opts = {
        "expand": True,
        "print_time": False,
        "ipopt.print_level": 5 if verbose else 0,
        "ipopt.tol": 1e-8,
        "ipopt.constr_viol_tol": 1e-7,
        "ipopt.max_iter": 3000,
        "ipopt.linear_solver": "mumps",
    }
    opts.update(ipopt_opts or {})
    t_build = time.perf_counter()
    solver = ca.nlpsol("solver", "ipopt", nlp, opts)
    t_build = time.perf_counter() - t_build
    t0 = time.perf_counter()
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    t_solve = time.perf_counter() - t0
    st = solver.stats()
    wsol = np.array(sol["x"]).ravel()
    gsol = np.array(sol["g"]).ravel()
    viol = np.maximum(np.maximum(np.array(lbg) - gsol, gsol - np.array(ubg)), 0.0).max()
    T = wsol[-1] * N
    return {
        "status": st["return_status"],
        "success": bool(st["success"]),
        "T": T,
        "objective": float(sol["f"]),
        "iterations": int(st["iter_count"]),
        "solve_s": t_solve,
        "ipopt_wall_s": st.get("t_wall_total", float("nan")),
        "build_s": t_build,
        "max_violation": float(viol),
        "nv": int(nlp["x"].shape[0]),
        "ng": int(nlp["g"].shape[0]),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("problem", nargs="+", help="JSON files written by `cuspidal plan pair --export`")
    ap.add_argument("--json", action="store_true", help="machine-readable output")
    ap.add_argument("--verbose", action="store_true", help="Ipopt iteration log")
    ap.add_argument("--repeat", type=int, default=1, help="solve this many times, report the fastest")
    a = ap.parse_args()
    rows = []
    for f in a.problem:
        prob = json.load(open(f))
        best = None
        for _ in range(a.repeat):
            r = solve(prob, verbose=a.verbose)
            if best is None or r["solve_s"] < best["solve_s"]:
                best = r
        best["file"] = f
        best["robot"] = prob["robot"]["name"]
        best["N"] = prob["nodes"]
        best["T_guess"] = prob["guess"]["T"]
        best["ours"] = prob.get("ours")
        rows.append(best)
    if a.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"{'robot':<10} {'N':>4} {'T guess':>9} | {'T* ours':>10} {'its':>4} {'ms':>8} | "
          f"{'T* Ipopt':>10} {'its':>4} {'ms':>8} {'status':<18} | {'dT %':>7} {'speed-up':>8}")
    for r in rows:
        o = r["ours"] or {}
        to = o.get("T")
        dt = 100 * (to - r["T"]) / r["T"] if to is not None else float("nan")
        sp = r["solve_s"] * 1e3 / o["solve_ms"] if o.get("solve_ms") else float("nan")
        print(f"{r['robot']:<10} {r['N']:>4} {r['T_guess']:>9.4f} | {to if to is not None else float('nan'):>10.6f} "
              f"{o.get('iterations', 0):>4} {o.get('solve_ms', float('nan')):>8.1f} | {r['T']:>10.6f} "
              f"{r['iterations']:>4} {r['solve_s'] * 1e3:>8.1f} {r['status']:<18} | {dt:>7.3f} {sp:>8.2f}")


if __name__ == "__main__":
    sys.exit(main())
