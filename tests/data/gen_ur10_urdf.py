#!/usr/bin/env python3
"""Generate tests/data/ur10.urdf: a UR10 (CB3) URDF whose forward kinematics equals the standard DH
table of robots/ur10.toml exactly (to round-off) at every q, but whose joint axes are NOT the z
axes of their frames.

Plain Python (math only). Run from anywhere:  python3 tests/data/gen_ur10_urdf.py
It writes ur10.urdf next to itself, re-reads it and checks it against the DH model at 20 random q.

Construction (all frames rigid with the link they are named after):
  D_i       DH frame i (standard DH, D_0 = world = base_link), D_i = D_{i-1} Rz(q_i) M_i,
            M_i = Tz(d_i) Tx(a_i) Rx(alpha_i) (ur10.toml: sign +1, offset 0 for every joint).
  P_i       = D_{i-1} Rz(q_i): frame on joint axis i turning with link i (what UR's own URDF uses).
  C_i       a fixed, arbitrary rotation (rpy constants below), C_0 = identity.
  U_i       URDF link i frame = P_i C_i.   (U_i = D_i C_i is impossible in URDF: a URDF joint turns
            about an axis through its child frame origin, and D_i's origin is on axis i+1.)
  Then U_i = U_{i-1} O_i Rot(axis_i, q_i) with
            O_i    = C_{i-1}^T M_{i-1} C_i   (joint origin, M_0 = identity, so O_1 = C_1)
            axis_i = C_i^T z                 (a generic unit vector).
  tool0     fixed joint from link_6 with origin C_6^T M_6, so tool0 = D_6 exactly.
  Inertials (ur10.toml, given in D_i): D_i^-1 U_i = M_i^-1 C_i, so in U_i
            c_U = C_i^T (R_Mi c_D + p_Mi),   I_U = (C_i^T R_Mi) I_D (C_i^T R_Mi)^T,
            written with <origin xyz="c_U" rpy="0 0 0">.
  Limits/friction: ur10.toml (lower/upper +-2 pi, velocity = qd_max, effort = tau_max,
            <dynamics damping = viscous, friction = coulomb>).
URDF rpy convention: R = Rz(yaw) Ry(pitch) Rx(roll).
"""
import math
import os
import random
import xml.etree.ElementTree as ET

PI = math.pi

# ---- robots/ur10.toml (robots.md 2.1-2.3) ------------------------------------------------------
# (name, a, alpha, d, qd_max, tau_max, mass, com, inertia [ixx ixy ixz iyy iyz izz], viscous, coulomb)
UR10 = [
    ("shoulder_pan", 0.0, PI / 2, 0.1273, 2.0944, 330.0, 7.1, (0.021, 0.0, 0.027),
     (0.03408, 2e-05, -0.00425, 0.03529, 8e-05, 0.02156), 5.0, 10.0),
    ("shoulder_lift", -0.612, 0.0, 0.0, 2.0944, 330.0, 12.7, (0.38, 0.0, 0.158),
     (0.02814, 5e-05, -0.01561, 0.77068, 2e-05, 0.76943), 5.0, 10.0),
    ("elbow", -0.5723, 0.0, 0.0, 3.1416, 150.0, 4.27, (0.24, 0.0, 0.068),
     (0.01014, 8e-05, 0.00916, 0.30928, 0.0, 0.30646), 2.0, 5.0),
    ("wrist_1", 0.0, PI / 2, 0.163941, 3.1416, 56.0, 2.0, (0.0, 0.007, 0.018),
     (0.00296, -1e-05, 0.0, 0.00222, -0.00024, 0.00258), 1.0, 2.0),
    ("wrist_2", 0.0, -PI / 2, 0.1157, 3.1416, 56.0, 2.0, (0.0, 0.007, 0.018),
     (0.00296, -1e-05, 0.0, 0.00222, -0.00024, 0.00258), 1.0, 2.0),
    ("wrist_3", 0.0, 0.0, 0.0922, 3.1416, 56.0, 0.365, (0.0, 0.0, -0.026),
     (0.0004, 0.0, 0.0, 0.00041, 0.0, 0.00034), 1.0, 2.0),
]
Q_MIN, Q_MAX = -2 * PI, 2 * PI

# ---- the arbitrary fixed rotations C_1..C_6 (roll, pitch, yaw), deterministic -----------------
C_RPY = [
    (0.3, -0.7, 1.1),
    (-1.2, 0.4, 2.5),
    (2.0, 1.0, -0.6),
    (0.9, -1.3, -2.2),
    (-0.5, 0.8, 0.35),
    (1.7, -0.25, 2.9),
]


# ---- 4x4 homogeneous-matrix helpers -----------------------------------------------------------
def mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def ident():
    return [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]


def trans(x, y, z):
    t = ident()
    t[0][3], t[1][3], t[2][3] = x, y, z
    return t


def rot_x(t):
    c, s = math.cos(t), math.sin(t)
    return [[1.0, 0.0, 0.0, 0.0], [0.0, c, -s, 0.0], [0.0, s, c, 0.0], [0.0, 0.0, 0.0, 1.0]]


def rot_y(t):
    c, s = math.cos(t), math.sin(t)
    return [[c, 0.0, s, 0.0], [0.0, 1.0, 0.0, 0.0], [-s, 0.0, c, 0.0], [0.0, 0.0, 0.0, 1.0]]


def rot_z(t):
    c, s = math.cos(t), math.sin(t)
    return [[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]


def rot_axis(axis, t):
    """Rodrigues rotation about a unit axis."""
    x, y, z = axis
    n = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / n, y / n, z / n
    c, s, v = math.cos(t), math.sin(t), 1.0 - math.cos(t)
    return [
        [c + x * x * v, x * y * v - z * s, x * z * v + y * s, 0.0],
        [y * x * v + z * s, c + y * y * v, y * z * v - x * s, 0.0],
        [z * x * v - y * s, z * y * v + x * s, c + z * z * v, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ]


def from_rpy(xyz, rpy):
    r, p, y = rpy
    return mul(trans(*xyz), mul(rot_z(y), mul(rot_y(p), rot_x(r))))


def inv(t):
    r = [[t[j][i] for j in range(3)] for i in range(3)]
    p = [-sum(r[i][k] * t[k][3] for k in range(3)) for i in range(3)]
    return [r[0] + [p[0]], r[1] + [p[1]], r[2] + [p[2]], [0.0, 0.0, 0.0, 1.0]]


def to_rpy(t):
    """(xyz, rpy) with R = Rz(y) Ry(p) Rx(r); the C constants keep |pitch| away from pi/2."""
    r = math.atan2(t[2][1], t[2][2])
    p = math.atan2(-t[2][0], math.hypot(t[0][0], t[1][0]))
    y = math.atan2(t[1][0], t[0][0])
    assert abs(abs(p) - PI / 2) > 1e-3, "gimbal lock in rpy extraction"
    return (t[0][3], t[1][3], t[2][3]), (r, p, y)


def r3(t):
    return [row[:3] for row in t[:3]]


def m3mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def m3t(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]


def m3v(a, v):
    return [sum(a[i][k] * v[k] for k in range(3)) for i in range(3)]


def sym(v):
    ixx, ixy, ixz, iyy, iyz, izz = v
    return [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]


def dh_m(a, alpha, d):
    return mul(trans(0.0, 0.0, d), mul(trans(a, 0.0, 0.0), rot_x(alpha)))


def dh_fk(q):
    """DH frames D_1..D_6 of robots/ur10.toml (sign +1, offset 0)."""
    t, out = ident(), []
    for row, qi in zip(UR10, q):
        t = mul(t, mul(rot_z(qi), dh_m(row[1], row[2], row[3])))
        out.append(t)
    return out


# ---- build the URDF ---------------------------------------------------------------------------
def f(x):
    """Full-precision float text (repr round-trips exactly); -0.0 -> 0.0."""
    x = float(x) + 0.0
    return repr(x)


def fv(v):
    return " ".join(f(x) for x in v)


def build():
    C = [ident()] + [from_rpy((0.0, 0.0, 0.0), rpy) for rpy in C_RPY]  # C[0] .. C[6]
    M = [ident()] + [dh_m(r[1], r[2], r[3]) for r in UR10]  # M[0] = I, M[1..6]
    lines = [
        '<?xml version="1.0"?>',
        "<!-- GENERATED by tests/data/gen_ur10_urdf.py: do not edit by hand.",
        "     UR10 (CB3) test model: forward kinematics identical to the standard DH table of",
        "     robots/ur10.toml (robots.md 2.1) at every q, with URDF link frames turned by fixed",
        "     arbitrary rotations so that no joint axis is z. tool0 = DH frame 6. Inertials, limits",
        "     and friction equal ur10.toml (robots.md 2.2-2.4; friction values are ur10.toml's",
        "     ASSUMPTIONS). See the generator's docstring for the construction. -->",
        '<robot name="ur10_rotated_frames">',
        '  <link name="base_link"/>',
    ]
    for i in range(1, 7):
        name, a, alpha, d, qd, tau, mass, com, inertia, visc, coul = UR10[i - 1]
        # joint origin and axis
        o = mul(m3t4(C[i - 1]), mul(M[i - 1], C[i]))
        xyz, rpy = to_rpy(o)
        axis = [C[i][2][0], C[i][2][1], C[i][2][2]]  # C_i^T z = third row of C_i
        # inertial in U_i: D_i^-1 U_i = M_i^-1 C_i
        ct = r3(C[i])
        ct = m3t(ct)  # C_i^T
        rm = r3(M[i])
        pm = [M[i][0][3], M[i][1][3], M[i][2][3]]
        c_u = m3v(ct, [x + y for x, y in zip(m3v(rm, com), pm)])
        g = m3mul(ct, rm)
        i_u = m3mul(m3mul(g, sym(inertia)), m3t(g))
        parent = "base_link" if i == 1 else "link_%d" % (i - 1)
        lines += [
            '  <link name="link_%d">' % i,
            "    <inertial>",
            '      <origin xyz="%s" rpy="0 0 0"/>' % fv(c_u),
            '      <mass value="%s"/>' % f(mass),
            '      <inertia ixx="%s" ixy="%s" ixz="%s" iyy="%s" iyz="%s" izz="%s"/>'
            % (f(i_u[0][0]), f(i_u[0][1]), f(i_u[0][2]), f(i_u[1][1]), f(i_u[1][2]), f(i_u[2][2])),
            "    </inertial>",
            "  </link>",
            '  <joint name="%s_joint" type="revolute">' % name,
            '    <parent link="%s"/>' % parent,
            '    <child link="link_%d"/>' % i,
            '    <origin xyz="%s" rpy="%s"/>' % (fv(xyz), fv(rpy)),
            '    <axis xyz="%s"/>' % fv(axis),
            '    <limit lower="%s" upper="%s" velocity="%s" effort="%s"/>'
            % (f(Q_MIN), f(Q_MAX), f(qd), f(tau)),
            '    <dynamics damping="%s" friction="%s"/>' % (f(visc), f(coul)),
            "  </joint>",
        ]
    xyz, rpy = to_rpy(mul(m3t4(C[6]), M[6]))
    lines += [
        '  <link name="tool0"/>',
        '  <joint name="flange_tool0" type="fixed">',
        '    <parent link="link_6"/>',
        '    <child link="tool0"/>',
        '    <origin xyz="%s" rpy="%s"/>' % (fv(xyz), fv(rpy)),
        "  </joint>",
        "</robot>",
        "",
    ]
    return "\n".join(lines)


def m3t4(t):
    """Inverse of a pure rotation (transpose), as 4x4."""
    r = m3t(r3(t))
    return [r[0] + [0.0], r[1] + [0.0], r[2] + [0.0], [0.0, 0.0, 0.0, 1.0]]


# ---- self-check: re-read the written file and compare with the DH model -----------------------
def floats(s):
    return [float(x) for x in s.split()]


def check(path):
    root = ET.parse(path).getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    links = {l.get("name"): l for l in root.findall("link")}
    # walk the chain base_link -> tool0
    chain, cur = [], "base_link"
    while True:
        nxt = [j for j in joints.values() if j.find("parent").get("link") == cur]
        if not nxt:
            break
        assert len(nxt) == 1
        chain.append(nxt[0])
        cur = nxt[0].find("child").get("link")
    assert cur == "tool0" and len(chain) == 7
    moving = [j for j in chain if j.get("type") != "fixed"]
    for j in moving:
        ax = floats(j.find("axis").get("xyz"))
        nz = sum(1 for x in ax if abs(x) > 1e-3)
        assert nz >= 2, "axis %s of %s is (nearly) a coordinate axis" % (ax, j.get("name"))
    rng = random.Random(20240501)
    max_pos = max_rot = max_com = max_inr = max_link = 0.0
    for _ in range(20):
        q = [rng.uniform(Q_MIN, Q_MAX) for _ in range(6)]
        d = dh_fk(q)
        t, k = ident(), 0
        for j in chain:
            o = j.find("origin")
            t = mul(t, from_rpy(floats(o.get("xyz")), floats(o.get("rpy"))))
            if j.get("type") == "fixed":
                continue
            t = mul(t, rot_axis(floats(j.find("axis").get("xyz")), q[k]))
            # link frame must be D_{k} Rz(q) C_{k+1}: check its origin lies at D_{k} origin
            dprev = ident() if k == 0 else d[k - 1]
            max_link = max(max_link, max(abs(t[r][3] - dprev[r][3]) for r in range(3)))
            # inertial: world COM and world inertia vs the DH model
            inn = links[j.find("child").get("link")].find("inertial")
            c_u = floats(inn.find("origin").get("xyz"))
            it = inn.find("inertia")
            i_u = sym([float(it.get(key)) for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")])
            w_u = [x + y for x, y in zip(m3v(r3(t), c_u), [t[0][3], t[1][3], t[2][3]])]
            row = UR10[k]
            w_d = [x + y for x, y in zip(m3v(r3(d[k]), row[7]), [d[k][0][3], d[k][1][3], d[k][2][3]])]
            max_com = max(max_com, max(abs(x - y) for x, y in zip(w_u, w_d)))
            iw_u = m3mul(m3mul(r3(t), i_u), m3t(r3(t)))
            iw_d = m3mul(m3mul(r3(d[k]), sym(row[8])), m3t(r3(d[k])))
            max_inr = max(max_inr, max(abs(iw_u[a][b] - iw_d[a][b]) for a in range(3) for b in range(3)))
            k += 1
        tool = t
        max_pos = max(max_pos, max(abs(tool[r][3] - d[5][r][3]) for r in range(3)))
        max_rot = max(max_rot, max(abs(tool[r][c] - d[5][r][c]) for r in range(3) for c in range(3)))
    print("self-check over 20 random q in [-2pi, 2pi]:")
    print("  tool0 vs DH frame 6: max position error %.3e m, max rotation-matrix entry error %.3e"
          % (max_pos, max_rot))
    print("  link frame origins on the joint axes (vs DH frame i-1 origins): max %.3e m" % max_link)
    print("  world COM error %.3e m, world inertia entry error %.3e kg m^2" % (max_com, max_inr))
    assert max(max_pos, max_rot, max_link, max_com) < 1e-12, "FK / COM mismatch"
    assert max_inr < 1e-12, "inertia mismatch"
    print("OK")


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    path = os.path.join(here, "ur10.urdf")
    with open(path, "w") as fh:
        fh.write(build())
    print("wrote", path)
    check(path)


if __name__ == "__main__":
    main()
