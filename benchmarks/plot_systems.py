"""Plots of typical closed-loop traces for docs/systems.md (run by hand, needs matplotlib).

    python benchmarks/plot_systems.py              # every system below -> docs/img/<id>.png
    python benchmarks/plot_systems.py sc-t         # only these ids

Each figure shows one input drawn from the entry's default input box (fixed seed) and the
signals its S1 reads, with the S1 windows shaded. Importing this module plots nothing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stlfalsify.stl import robustness
from stlfalsify.systems import make

OUT_DIR = Path(__file__).resolve().parent.parent / "docs" / "img"


def _theta(bench, seed: int = 4) -> np.ndarray:
    box = bench.inputs.bounds
    return np.random.default_rng(seed).uniform(box[:, 0], box[:, 1], bench.inputs.dim)


def plot_sc(ax) -> None:
    """Steam condenser: Fs, measured pressure (with and without RQ1's delayed start) and Fcw."""
    bench, rq1 = make("sc-t"), make("sc-t", input_delay=5.0)
    t = bench.system.times
    u = bench.inputs.signals(_theta(bench), t)
    tr, tr1 = bench.system.simulate(u), rq1.system.simulate(u)
    rho, rho1 = robustness(bench.spec("S1"), tr)[0], robustness(rq1.spec("S1"), tr1)[0]
    ax[0].step(t, tr["Fs"][0], where="post", color="k")
    ax[0].set_ylabel("Fs [kg/s]")
    ax[1].plot(t, tr["Pm"][0], label=f"Pm (S1 robustness {rho:.2f})")
    lo, hi = tr1["P"][0].min(), tr1["P"][0].max()
    label = f"Pm, RQ1 start-up: Fs = 0 on [0, 5) ({rho1:.2f}; P spans {lo:.0f}-{hi:.0f})"
    ax[1].plot(t, tr1["Pm"][0], "--", label=label)
    ax[1].step(t, tr["P_ref"][0], where="post", color="k", lw=0.8, label="P_ref")
    ax[1].fill_between([30, 35], 86.5, 87.5, color="g", alpha=0.2, lw=0, label="S1: |error| <= 0.5")
    ax[1].set_ylim(80, 95)
    ax[1].set_ylabel("pressure [kPa]")
    ax[1].legend(fontsize=7, loc="upper right")
    ax[2].plot(t, tr["Fcw"][0], label="Fcw")
    ax[2].plot(t, tr1["Fcw"][0], "--", label="Fcw, RQ1 start-up")
    ax[2].set_ylabel("cooling flow [kg/s]")
    ax[2].legend(fontsize=7)
    ax[0].set_title("sc-t: steam condenser, PI pressure control (random Fs, 7 pieces)")


def plot_wtk(ax) -> None:
    """Water tank: reference and height with the S1 windows, and the PI inflow command."""
    bench = make("wtk-t")
    t = bench.system.times
    u = bench.inputs.signals(_theta(bench), t)
    tr = bench.system.simulate(u)
    rho, rho2 = (robustness(bench.spec(s), tr)[0] for s in ("S1", "S1-rq2"))
    ax[0].step(t, tr["h_ref"][0], where="post", color="k", lw=0.8, label="h_ref")
    ax[0].plot(t, tr["h"][0], label=f"h (S1 {rho:.2f}, S1-rq2 {rho2:.2f})")
    for a, b in ((5, 6), (11, 12), (17, 18)):
        ax[0].axvspan(a, b, color="g", alpha=0.2, lw=0)
    ax[0].set_ylabel("height [m]")
    ax[0].legend(fontsize=7)
    ax[1].plot(t, tr["error"][0], label="error = |h_ref - h|")
    ax[1].axhline(0.2, color="g", lw=0.8, label="S1 threshold 0.2 (windows shaded above)")
    ax[1].axhline(1.0, color="r", lw=0.8, label="S1-rq2 threshold 1")
    ax[1].set_ylim(0, 3)
    ax[1].set_ylabel("error [m]")
    ax[1].legend(fontsize=7)
    ax[2].plot(t, tr["V"][0])
    ax[2].set_ylabel("inflow V")
    ax[0].set_title("wtk-t: water tank, discrete PI level control (random h_ref, 4 pieces)")


def plot_acc(ax) -> None:
    """ACC: a random lead command and a hard early braking, the gap to d_safe, speeds, command."""
    bench = make("acc-t")
    t = bench.system.times
    theta = np.vstack([_theta(bench), [-1.0] * 5 + [0.0] * 5])
    tr = bench.system.simulate(bench.inputs.signals(theta, t))
    rho = robustness(bench.spec("S1"), tr)
    cases = zip(("random in_lead", "lead brakes 25 s"), ("C0", "C3"), strict=True)
    for i, (label, color) in enumerate(cases):
        ax[0].step(t, tr["in_lead"][i], where="post", color=color, label=label)
        gap = tr["d_rel"][i] - tr["d_safe"][i]
        ax[1].plot(t, gap, color=color, label=f"{label} (S1 robustness {rho[i]:.2f})")
        ax[1].fill_between(t, -8, 40, where=tr["spacing_mode"][i] > 0, color=color, alpha=0.15,
                           lw=0, step="post")  # fmt: skip
        ax[2].plot(t, tr["v_ego"][i], color=color, label=f"v_ego, {label}")
        ax[2].plot(t, tr["v_lead"][i], "--", color=color, lw=0.9, label=f"v_lead, {label}")
        ax[3].plot(t, tr["a_ego"][i], color=color, lw=0.9)
    ax[0].set_ylabel("in_lead [m/s²]")
    ax[0].legend(fontsize=7, loc="lower right")
    ax[1].axhline(0, color="k", lw=0.8)
    ax[1].set_ylim(-8, 40)
    ax[1].set_ylabel("d_rel - d_safe [m]")
    ax[1].legend(fontsize=7, loc="upper right", title="shaded: spacing control", title_fontsize=7)
    ax[2].set_ylabel("speed [m/s]")
    ax[2].legend(fontsize=6, ncol=2, loc="lower left")
    for limit in (-3, 2):
        ax[3].axhline(limit, color="k", lw=0.6)
    ax[3].set_ylabel("a_ego cmd [m/s²]")
    ax[0].set_title("acc-t: ACC under MPC (RQ2 setting, 10 pieces of 5 s)", fontsize=9)


def plot_lka(ax) -> None:
    """LKA: the road curvature, the lateral deviation and the steering for three starts."""
    bench = make("lka-t")
    t = bench.system.times
    rand = _theta(bench)
    cases = [
        ("nominal Vx=15, e1=e2=0", np.array([15.0, 0.0, 0.0])),
        (f"random Vx={rand[0]:.1f}, e1={rand[1]:.2f}, e2={rand[2]:.3f}", rand),
        ("Vx=25, e1=-0.5, e2=-0.1 (heading outward)", np.array([25.0, -0.5, -0.1])),
    ]
    for k, (label, theta) in enumerate(cases):
        tr = bench.system.simulate(bench.inputs.signals(theta, t))
        if k == 0:
            ax[0].plot(t, 1e3 * tr["curvature"][0], "k")
        rho = robustness(bench.spec("S1-rq2"), tr)[0]
        ax[1].plot(t, tr["e1"][0], label=f"{label} (S1 {rho:+.2f})")
        ax[2].plot(t, tr["steering"][0])
    ax[0].set_ylabel("curvature [1e-3/m]")
    ax[1].axhspan(-0.85, 0.85, color="g", alpha=0.12, lw=0, label="S1: |e1| < 0.85")
    ax[1].set_ylim(-1.1, 1.1)
    ax[1].set_ylabel("e1 [m]")
    ax[1].legend(fontsize=7, loc="upper right")
    for limit in (-0.26, 0.26):
        ax[2].axhline(limit, color="r", lw=0.8)
    ax[2].set_ylabel("steering [rad]")
    ax[0].set_title("lka-t: lane keeping, adaptive MPC on the steering (road: 15 m/s profile)")


def plot_cstr(ax) -> None:
    """CSTR: a random and a falsifying disturbance, the concentration, the error and T, Tc."""
    import stlfalsify

    bench = make("cstr-t")
    t = bench.system.times
    res = stlfalsify.falsify("cstr-t", "S1", solver="cmaes", budget=300, seed=0)
    tr = bench.system.simulate(bench.inputs.signals(np.vstack([_theta(bench), res.best_params]), t))
    rho = robustness(bench.spec("S1"), tr)
    fals = f"CMA-ES, falsifying after {res.n_simulations} sims"
    ax[0].step(t, tr["dist"][0], where="post", color="k", label="dist (random)")
    ax[0].step(t, tr["dist"][1], "--", where="post", color="C3", label=f"dist ({fals})")
    ax[0].set_ylabel("dist [kgmol/m³]")
    ax[0].legend(fontsize=7, loc="upper left")
    ax[1].plot(t, tr["r"][0], color="k", lw=0.8, label="r")
    ax[1].plot(t, tr["RC"][0], label=f"RC = CA + dist (S1 robustness {rho[0]:.2f})")
    ax[1].plot(t, tr["RC"][1], "--", color="C3", label=f"RC, falsifying ({rho[1]:.2f})")
    ax[1].fill_between([25, 30], 1.5, 2.5, color="g", alpha=0.2, lw=0, label="S1 band")
    ax[1].set_ylim(0, 10)
    ax[1].set_ylabel("conc. [kgmol/m³]")
    ax[1].legend(fontsize=7, loc="upper right")
    ax[2].plot(t, tr["error"][0], label="error = |r - RC|, random")
    ax[2].plot(t, tr["error"][1], "--", color="C3", label="error, falsifying")
    ax[2].axhline(0.5, color="g", lw=0.8, label="S1 threshold 0.5 on [25, 30]")
    ax[2].axvspan(25, 30, color="g", alpha=0.15, lw=0)
    ax[2].set_ylim(0, 1.0)
    ax[2].set_ylabel("error")
    ax[2].legend(fontsize=7, loc="upper left")
    ax[3].plot(t, tr["Tc"][0], label="Tc (NMPC)")
    ax[3].plot(t, tr["T"][0], label="T (reactor)")
    ax[3].plot(t, tr["Tc"][1], "--", color="C3", lw=0.8, label="Tc, falsifying")
    ax[3].set_ylabel("temperature [K]")
    ax[3].legend(fontsize=7, loc="upper left", ncol=3)
    ax[0].set_title("cstr-t: exothermic CSTR, NMPC + EKF (random dist, 6 pieces)")


def plot_wt(ax) -> None:
    """Wind turbine: a random 9-piece wind, the filtered pitch against S1, rotor speed, torque."""
    bench = make("wt-t")
    t = bench.system.times
    tr = bench.system.simulate(bench.inputs.signals(_theta(bench), t))
    rho = robustness(bench.spec("S1"), tr)[0]
    ax[0].step(t, tr[bench.system.inputs[0].name][0], where="post", color="k")
    ax[0].set_ylabel("wind [m/s]")
    ax[1].plot(t, tr["theta"][0], label=f"filtered pitch (S1 robustness {rho:.2f})")
    ax[1].axhline(14.2, color="r", lw=0.8, label="S1 threshold 14.2 deg on [30, 630]")
    ax[1].set_ylabel("pitch [deg]")
    ax[1].legend(fontsize=7, loc="upper left")
    ax[2].plot(t, tr["Omega"][0])
    ax[2].set_ylabel("rotor speed [rpm]")
    ax[3].plot(t, tr["Mg"][0] / 1e3)
    ax[3].set_ylabel("torque [kN m]")
    ax[0].set_title("wt-t: wind turbine, gain-scheduled pitch PI + DISCON torque (random wind)")


def plot_afc(ax) -> None:
    """Fuel control: pedal and engine speed, the normalised A/F error mu against S1, A/F."""
    bench = make("afc-t")
    t = bench.system.times
    tr = bench.system.simulate(bench.inputs.signals(_theta(bench), t))
    rho = robustness(bench.spec("S1"), tr)[0]
    ax[0].step(t, tr["Pedal_Angle"][0], where="post", color="k", label="pedal [deg]")
    ax[0].step(t, tr["Engine_Speed"][0] / 10, where="post", color="C1", label="speed [10 rpm]")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[1].plot(t, tr["mu"][0], label=f"mu (S1 robustness {rho:.3f})")
    ax[1].axhline(0.2, color="r", lw=0.8, label="S1 threshold 0.2")
    ax[1].set_ylabel("mu")
    ax[1].legend(fontsize=7, loc="upper right")
    ax[2].plot(t, tr["AF"][0], label="AF")
    ax[2].plot(t, tr["AFref"][0], "k", lw=0.8, label="AFref")
    ax[2].set_ylabel("air/fuel")
    ax[2].legend(fontsize=7, loc="lower right")
    ax[0].set_title("afc-t: abstract fuel control, PI + feed-forward (random inputs, 5 pieces)")


def plot_lr(ax) -> None:
    """LR: x and y against the plan, and the lander's thrusts, for three starts."""
    bench = make("lr-t")
    t = bench.system.times
    rand = _theta(bench)
    cases = [
        ("xpos0=-5", np.array([-5.0])),
        (f"random xpos0={rand[0]:.2f}", rand),
        ("xpos0=2", np.array([2.0])),
    ]
    for k, (label, theta) in enumerate(cases):
        tr = bench.system.simulate(bench.inputs.signals(theta, t))
        rho = robustness(bench.spec("S1-rq2"), tr)[0]
        line = ax[0].plot(t, tr["x"][0], label=f"{label} (S1-rq2 {rho:+.3f})")[0]
        ax[0].plot(t, tr["x_ref"][0], "--", color=line.get_color(), lw=0.8)
        ax[1].plot(t, tr["y"][0], color=line.get_color())
        ax[1].plot(t, tr["y_ref"][0], "--", color=line.get_color(), lw=0.8)
        if k == 1:
            ax[2].step(t, tr["u1"][0], where="post", label="u1 (left)")
            ax[2].step(t, tr["u2"][0], where="post", label="u2 (right)")
    for a in ax[:2]:
        a.axvspan(14.8, 15.0, color="g", alpha=0.2, lw=0)
    ax[0].set_ylabel("x [m]")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[1].axhline(10.0, color="r", lw=0.8)
    ax[1].set_ylabel("y [m] (dashed: plan)")
    for limit in (0.0, 8.0):
        ax[2].axhline(limit, color="r", lw=0.8)
    ax[2].set_ylabel("thrust [N]")
    ax[2].legend(fontsize=7, loc="upper left")
    ax[0].set_title("lr-t: rocket landing, fuel-optimal plan (10 s) + LTV-QP lander")


def plot_apv(ax) -> None:
    """Parking valet: x and y errors against S1-rq2, the applied speed and steering."""
    bench = make("apv-t")
    t = bench.system.times
    rand = _theta(bench)
    cases = [
        ("nominal start (4, 12)", np.array([4.0, 12.0])),
        (f"random start ({rand[0]:.2f}, {rand[1]:.2f})", rand),
    ]
    for k, (label, theta) in enumerate(cases):
        tr = bench.system.simulate(bench.inputs.signals(theta, t))
        rho = robustness(bench.spec("S1-rq2"), tr)[0]
        style = "-" if k == 0 else "--"
        ax[0].plot(
            t, tr["x_error"][0], style, color="C0", label=f"x_error, {label} (S1-rq2 {rho:+.2f})"
        )
        ax[0].plot(t, tr["y_error"][0], style, color="C1", label=f"y_error, {label}")
        ax[1].plot(t, tr["v"][0], style, color="C2")
        ax[2].plot(t, np.degrees(tr["delta"][0]), style, color="C3")
        ax[2].plot(t, np.degrees(tr["theta"][0]), style, color="k", lw=0.8)
    ax[0].axhline(1.0, color="r", lw=0.8, label="S1 threshold 1 m")
    ax[0].set_ylim(0, 1.2)
    ax[0].set_ylabel("error [m]")
    ax[0].legend(fontsize=6, loc="upper right")
    for limit in (-6.5, 6.5):
        ax[1].axhline(limit, color="r", lw=0.8)
    ax[1].set_ylabel("v [m/s]")
    for limit in (-45, 45):
        ax[2].axhline(limit, color="r", lw=0.8)
    ax[2].set_ylabel("delta (colour), theta (black) [deg]")
    ax[0].set_title("apv-t: parking valet, SCP plan + LTV-MPC tracker (plan re-solved per start)")


#: id -> (number of panels, plotting function)
PLOTS = {
    "acc-t": (4, plot_acc),
    "afc-t": (3, plot_afc),
    "apv-t": (3, plot_apv),
    "cstr-t": (4, plot_cstr),
    "lka-t": (3, plot_lka),
    "lr-t": (3, plot_lr),
    "sc-t": (3, plot_sc),
    "wt-t": (4, plot_wt),
    "wtk-t": (3, plot_wtk),
}


def main(argv: list[str] | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("ids", nargs="*", help=f"systems to plot (default: {', '.join(PLOTS)})")
    args = parser.parse_args(argv)
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    for bench_id in args.ids or PLOTS:
        rows, plot = PLOTS[bench_id]
        fig, ax = plt.subplots(rows, 1, figsize=(7, 1.6 * rows + 0.7), sharex=True)
        plot(ax)
        ax[-1].set_xlabel("t [s]")
        fig.tight_layout()
        path = OUT_DIR / f"{bench_id}.png"
        fig.savefig(path, dpi=85)
        plt.close(fig)
        print(f"wrote {path} ({path.stat().st_size / 1024:.0f} kB)")


if __name__ == "__main__":
    main()
