"""Figure of an identification: measured against model, for each experiment."""

from __future__ import annotations

import numpy as np


def identification_figure(ident, path) -> None:
    """Write a PNG: frequency response (magnitude, phase), creep step, hysteresis loops."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cf, plan = ident.creep, ident.plan
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    if ident.error_lines is not None:
        # relative error of the linear part on held-out lines, and the bound W_m
        fl, el, sl = ident.error_lines
        ax[0, 0].loglog(
            fl, np.maximum(el, 1e-5), ".", ms=2, color="0.5", label="held-out |Y/(ĜX̂) − 1|"
        )
        ax[0, 0].loglog(fl, np.maximum(sl, 1e-5), "-", lw=0.6, color="0.8", label="its noise σ")
        ax[0, 0].loglog(ident.W_m_grid, ident.W_m_envelope, "o", ms=3, label="envelope × margin")
        fg = np.geomspace(1.0, 5000.0, 400)
        ax[0, 0].loglog(fg, ident.W_m_at(fg), "-", lw=1.5, color="C3", label="|W_m(jω)|")
        ax[0, 0].set(
            xlabel="frequency (Hz)",
            ylabel="relative error",
            title="linear part: error and uncertainty bound W_m",
        )
        ax[0, 0].legend(fontsize=7)
    m = ident.model
    f = np.geomspace(1.0, 5000.0, 600)
    G = m.G()
    hm = np.array([complex(G(2j * np.pi * v)) for v in f]) * np.exp(-2j * np.pi * f * m.delay)
    ax[0, 1].loglog(f, np.abs(hm), "-", lw=1.2, label="|Ĝ| (delay, modes)")
    ax2 = ax[0, 1].twinx()
    ax2.semilogx(f, np.degrees(np.unwrap(np.angle(hm))), "--", lw=0.8, color="C1")
    ax2.set_ylabel("phase (deg)")
    ax[0, 1].set(
        xlabel="frequency (Hz)",
        ylabel="|G|",
        title=f"identified G: delay {m.delay * plan.fs:.2f} samples, {len(m.extra_modes)} modes",
    )
    ax[1, 0].semilogx(cf.t, cf.y, ".", ms=3, label="measured (binned)")
    ax[1, 0].semilogx(
        cf.t,
        cf.fitted(cf.t),
        "-",
        lw=1.2,
        label="model",
    )
    ax[1, 0].set(xlabel="time after the step (s)", ylabel="y (µm)", title="creep step")
    ax[1, 0].legend(fontsize=8)
    u = plan.part("triangles", plan.u)
    ax[1, 1].plot(
        u, plan.part("triangles", ident.y), "-", lw=2.0, color="C0", alpha=0.5, label="measured"
    )
    ax[1, 1].plot(u, plan.part("triangles", ident.y_model), "--", lw=0.8, color="k", label="model")
    ax[1, 1].set(
        xlabel="u (V)",
        ylabel="y (µm)",
        title=f"held-out triangles, NRMSE {100 * ident.model_error:.3f} %",
    )
    ax[1, 1].legend(fontsize=8)
    fig.suptitle("pms identify: measured vs model")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
