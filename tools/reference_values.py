"""Independent reference values for fbilc's tests (scipy / python-control).

Not needed to build, run or test fbilc: the values it prints are pinned in the
Rust tests, which name this script as their source. Rerun with
    pip install numpy scipy control && python3 tools/reference_values.py
"""
import numpy as np
import scipy.signal as sig
from scipy.linalg import expm, toeplitz, cho_factor, cho_solve, lstsq
import control

np.set_printoptions(precision=17)

ts = 0.01
# (5.1) with Table 1: Rf = 15, Lf = 1, km = 0.5, J = 2, f = 2
Rf, Lf, km, J, f = 15.0, 1.0, 0.5, 2.0, 2.0
A = np.array([[-Rf / Lf, 0, 0], [km / J, -f / J, 0], [0, 1, 0]])
B = np.array([[1 / Lf], [0], [0]])
C = np.array([[0, 0, 1.0]])
D = np.array([[0.0]])
sysd = control.c2d(control.ss(A, B, C, D), ts, method="zoh")
print("ZOH Table 1 (python-control c2d zoh)")
print("Ad =", repr(sysd.A))
print("Bd =", repr(sysd.B.ravel()))
Ad_s, Bd_s, *_ = sig.cont2discrete((A, B, C, D), ts, method="zoh")
print("max |python-control - scipy| =", np.abs(Ad_s - sysd.A).max(), np.abs(Bd_s - sysd.B).max())

# printed (5.3)
Ap = np.array([[0.8187, 0, 0], [0.4526, 0.9975, 0], [0.0023, 0.0100, 1]])
Bp = np.array([[0.0], [0.0197], [0.0211]])
Cp = np.array([[0, 0, 1.0]])


def pid_tf(kp, ki, kd):
    # C(z) = Kp + Ki Ts z/(z-1) + Kd (z-1)/(Ts z)   (2.2)
    num = np.polyadd(np.polyadd(kp * np.array([1.0, -1.0, 0.0]), ki * ts * np.array([1.0, 0.0, 0.0])),
                     (kd / ts) * np.array([1.0, -2.0, 1.0]))
    den = np.array([1.0, -1.0, 0.0])
    return control.tf(num, den, ts)


def markov(sys, n):
    # scipy.signal.dimpulse gives the true Markov parameters of a discrete system
    # (python-control's impulse_response scales a discrete impulse by 1/Ts).
    ss = control.ss(sys)
    _, (h,) = sig.dimpulse((ss.A, ss.B, ss.C, ss.D, ts), n=n)
    return h.ravel()


def closed_loop(Ad, Bd, Cd, kp, ki, kd):
    H = control.ss(Ad, Bd, Cd, 0, ts)
    Cz = pid_tf(kp, ki, kd)
    Gc = control.feedback(H, Cz)          # u_ff -> y : H/(1+HC)
    Gs = control.feedback(H * Cz, 1)      # y_d -> y : HC/(1+HC)
    return H, Cz, Gc, Gs


for name, (Ad, Bd, Cd) in {"printed": (Ap, Bp, Cp), "zoh": (sysd.A, sysd.B, sysd.C)}.items():
    H, Cz, Gc, Gs = closed_loop(Ad, Bd, Cd, 0.2, 0.1, 0.05)
    L = H * Cz
    num, den = control.tfdata(control.tf(L))
    # characteristic polynomial 1 + L = 0 -> den + num
    n = np.asarray(num[0][0]); d = np.asarray(den[0][0])
    n = np.pad(n, (len(d) - len(n), 0))
    roots = np.roots(d + n)
    print(f"\n[{name}] closed-loop poles (roots of (4.4), numpy.roots):")
    for r in sorted(roots, key=lambda z: (-abs(z), z.imag)):
        print(f"   {r.real:.15f} {r.imag:+.15f}j  |z|={abs(r):.15f}")
    # Markov parameters of Gc via impulse response
    N = 10
    print(f"[{name}] Markov g_0..g_{N}:", repr(markov(Gc, N + 1)))

# Full Section 5.2 pipeline prototype on the printed model
Ad, Bd, Cd = Ap, Bp, Cp
H, Cz, Gc, Gs = closed_loop(Ad, Bd, Cd, 0.2, 0.1, 0.05)
T = 10.0
N = int(round(T / ts))
t = np.arange(N + 1) * ts
yd = 1.25 * t * (T - t)
g = markov(Gc, N + 1)
G = np.tril(toeplitz(g[1:N + 1]))
_, dres = control.forced_response(Gs, T=t, U=yd)
d = np.asarray(dres).ravel()[1:]
Q = np.eye(N); R = 0.1 * np.eye(N); S = 0.01 * np.eye(N)
M = G.T @ Q @ G + R + S
cf = cho_factor(M)
beta = np.linalg.norm(cho_solve(cf, R), 2)
Lu = cho_solve(cf, G.T @ Q @ G + R)
Le = cho_solve(cf, G.T @ Q)
print("\nbeta (4.27) =", beta, " via (4.6):", np.linalg.norm(Lu - Le @ G, 2))
print("g1 =", g[1], " cond(G_d) =", np.linalg.cond(G))
u = np.zeros(N)
rmse = []
for k in range(21):
    y = G @ u + d
    e = yd[1:] - y
    # e(0) = 0 because y(0) = 0 and yd(0) = 0
    rmse.append(np.sqrt((np.sum(e ** 2) + (yd[0]) ** 2) / (N + 1)))
    if k < 20:
        u = Lu @ u + Le @ e
print("RMSE per trial:", repr(np.array(rmse)))


# Algorithm 2 on trial kappa = 20: total input u = u_ff + u_fb over t = 1..N,
# u_fb from the PID (2.5) on e(0..N) with e(-1) = 0; u_ff(N) holds u_ff(N-1).
e_full = np.concatenate([[yd[0]], yd[1:] - (G @ u + d)])
kp, ki, kd = 0.2, 0.1, 0.05
ufb = kp * e_full + ki * ts * np.cumsum(e_full) + kd / ts * np.diff(np.concatenate([[0.0], e_full]))
uff_full = np.concatenate([u, [u[-1]]])
utot = uff_full + ufb
phi = np.column_stack([e_full[1:], ts * np.cumsum(e_full)[1:], np.diff(e_full) / ts])
theta, res, rank, sv = lstsq(phi, utot[1:])
print("literal fit theta =", repr(theta), " residual norm =", np.linalg.norm(utot[1:] - phi @ theta),
      " cond(phi) =", sv[0] / sv[-1])
Hs = control.ss(Ad, Bd, Cd, 0, ts)
L = Hs * pid_tf(*theta)
num, den = control.tfdata(control.tf(L))
n = np.asarray(num[0][0]); dd = np.asarray(den[0][0]); n = np.pad(n, (len(dd) - len(n), 0))
print("literal fit max |z| =", max(abs(np.roots(dd + n))))

# Spectral norms of lower-triangular Toeplitz matrices, h_i = r^i cos(0.3 i)
for n, r in [(300, 0.9), (500, -0.7)]:
    h = r ** np.arange(n) * np.cos(0.3 * np.arange(n))
    T = np.tril(toeplitz(h))
    print(f"toeplitz n={n} r={r}: sigma_max = {np.linalg.norm(T, 2)!r}")

# Frequency response and stability margins of L = H C for the initial PID on (5.3)
H = control.ss(Ap, Bp, Cp, 0, ts)
L = H * pid_tf(0.2, 0.1, 0.05)
resp = control.frequency_response(L, [1.0])
val = complex(np.asarray(resp.complex).ravel()[0])
print("L(e^{j 1.0 Ts}) =", repr(val.real), repr(val.imag))
# The default (polynomial) method is ill-conditioned on this loop (poles at and
# near z = 1): its phase crossover 0.5178 rad/s is not one (L there is
# -2.36 - 0.39j). The FRD method evaluates L on a dense grid and agrees with
# direct evaluation.
w = np.logspace(np.log10(np.pi / ts * 1e-4), np.log10(np.pi / ts), 200000)
gm, pm, sm, wpc, wgc, wms = control.stability_margins(control.frd(L, w))
print("stability_margins (frd): gm, pm, sm, wpc, wgc, wms =", repr(gm), repr(pm), repr(sm), repr(wpc), repr(wgc), repr(wms))
print("stability_margins (poly, wrong here):", control.stability_margins(L))
