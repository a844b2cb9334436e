"""Learning control on the bench family: trial-domain ILC (pms.learn) and repetitive control.

    PYTHONPATH=python python benches/bench_learn.py [--benches paper seed100 ...] [--trials 20]
                                                    [--cache DIR] [--figures DIR] [--no-rc]

Each bench is identified from its own recording as ``pms reproduce`` does
(``pms.identify.identify``, fresh LVDT noise per experiment) and the designs are made on the
identified model as ``pms reproduce`` makes the ``composite_inner_ref`` rows it learns on (the
scenario's feed-forward, the reference-aware H∞ feedback inside Γ̂⁻¹ with the identified output
tones rejected; ``mixsyn``, one H∞ solve, on every bench for time). The learning uses the identified model and the identification's W_m
(``pms.paper.learning.learning_rows``); the raster shares the square's feedback. ``--cache``
keeps the identified models and designs (they are not what is timed here).

Benches: the paper bench (``default_bench()``, = "paper_like"), the named members and the
held-out seeds 100-102 (``pms.benches.HELD_OUT_SEEDS``; never tuned on).

Each ILC row: RMS(target − y_measured) per trial over the settled half (trial 1 unlearned),
then a fresh validation trial with new noise scored on the TRUE y; monotone = after the third
trial no trial more than 10 % above the best so far; mono±3σ = the same rule, a trial failing
it only by more than 3 standard errors of the difference (``pms.learn.is_monotone(sigma=)``,
σ from each trial's own scored half, ``pms.learn.rms_spread``; σ/rms = their pooled relative
size): at the LVDT floor one command's reruns spread by ±2-5 % and the best so far is the least
of many draws; u over the validation's settled half, and the run's samples at a limit. Trials
last at least 0.5 s (``learning_rows``' ``min_duration_s``: the sine's and the raster's
references continued). Repetitive control (sine600, N = 100 samples = three 600 Hz periods,
``design_repetitive``'s defaults: guard 3, command-gain cap 30), on the same tone-rejecting
design the ILC learns on, with the internal-model channel added where the identification found
an output disturbance (``rc_design``; 'w/o chan' is the same run without it): RMS of r − y (true) per 600 Hz period over 40 periods after the 24 ms
lead-in, in the Rust loop; ``trips`` = guard trips. Also the mean over 31-40 without the periods
an output step touches (its own and the 5 after) and with the table held at 0 (what the
feedback alone leaves there: the tones its resonant terms have not converged on yet, the step's
transient). The
RC step's latency: ``cargo run -p pms-core --release --example repetitive_latency``.
"""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

import numpy as np
import pms
from pms import identify, synthesis
from pms.design.composite import design_composite
from pms.design.feedforward import design_feedforward
from pms.learn import command_limits
from pms.paper.learning import learning_rows
from pms.paper.scenarios import LEAD_IN_SIGMA_S, SCENARIOS, default_bench, sine_with_lead_in
from pms.repetitive import design_repetitive, simulate_repetitive

FS = 20000.0
TAIL = 256


def bench_of(name: str):
    if name == "paper":
        return default_bench()
    if name.startswith("seed"):
        return pms.benches.draw(int(name[4:]))
    return pms.benches.named()[name]


def identified(name: str, bench, cache: Path | None):
    """(model, W_m, designs by scenario) for a bench: identified, then designed on it."""
    path = None if cache is None else cache / f"{name}.inner.pkl"
    if path is not None and path.exists():
        return pickle.loads(path.read_bytes())
    calls = [0]

    def run(u: np.ndarray) -> np.ndarray:
        calls[0] += 1
        return bench.simulate(np.asarray(u, float), FS, noise=True, seed=1000 + calls[0])

    ident = identify.identify(run, FS, u_min=float(bench.u_min), u_max=float(bench.u_max))
    model = ident.model
    designs = {}
    for sname in ("sine600", "square20"):
        sc = SCENARIOS[sname]
        ff = design_feedforward(
            model,
            FS,
            prefilter_hz=sc.prefilter_hz,
            reference_hz=sc.reference_hz,
            harmonics=sc.harmonics if sc.smooth else None,
        )
        fb = synthesis.design_feedback(model, method="mixsyn", reference_hz=sc.reference_hz)
        tones = [f for f, _, _ in ident.disturbance.tones] if ident.disturbance else []
        d = design_composite(
            model,
            FS,
            variant="inner",
            reference_hz=sc.reference_hz,
            feedback_design=fb,
            prefilter_hz=ff.prefilter_hz,
            feedforward_design=ff,
            reject_tones_hz=tones or None,
        )
        d.name = "composite_inner_ref"
        designs[sname] = d
    out = (model, ident.W_m, designs)
    if path is not None:
        path.write_bytes(pickle.dumps(out))
    return out


N_LEAD = round(
    24 * LEAD_IN_SIGMA_S * FS
)  # the sine's lead-in from rest: 12 ms rise + 12 ms fade-in
LATE_ON = 5000  # 0.25 s: the loop settled (the ILC scores the second half of 0.5 s trials)
STEP_PERIODS = 6  # the period an output step falls in and the 5 after it (10 ms)


def step_periods(bench, n_lead: int, periods: int) -> set[int]:
    """The 600 Hz periods (0-based, after the lead-in) an output step of the bench touches:
    the one it falls in and the STEP_PERIODS - 1 after it."""
    dist = getattr(bench, "disturbance", None)
    if dist is None or float(dist.step_um) == 0.0:
        return set()
    k = int(np.floor((float(dist.step_time_s) * FS - n_lead) / (FS / 600.0)))
    return {p for p in range(k, k + STEP_PERIODS) if 0 <= p < periods}


def rc_design(design, model):
    """The design the repetitive controller runs in: the ILC's, plus the internal-model channel
    (``design_composite(observer=True)``, F_d 1000 Hz order 6) where the identification found
    an output disturbance (the design rejects its tones). RC removes what repeats; the channel
    what does not (an output step, the tones the resonant terms have not converged on yet).
    Measured (mean RMS of periods 31-40 from rest, µm, without → with): two_modes_disturbed
    0.0227 → 0.0125 (its 120 / 73 Hz resonant terms run at 5 / 3 Hz bandwidth: wider ones
    raise the peak of |S| past the tone design's limit, and 10 Hz scored 0.0272), seed102
    0.0210 → 0.0163 (its output step in the window), seed100 0.0038 → 0.0114, seed101
    0.0053 → 0.0063. A channel refused by its own check (DesignInfeasible "observer: ...")
    leaves the design as it is."""
    if not design.info.get("tones_rejected_hz") or design.observer is not None:
        return design
    try:
        d = design_composite(
            model,
            FS,
            variant=design.variant,
            reference_hz=design.reference_hz,
            feedback_design=design.feedback_design,
            prefilter_hz=design.prefilter_hz,
            feedforward_design=design.feedforward_design,
            reject_tones_hz=design.info["tones_rejected_hz"],
            tone_bandwidth_hz=design.info["tone_bandwidth_hz"],
            observer=True,
        )
    except pms.DesignInfeasible as exc:
        if not str(exc).startswith("observer:"):
            raise
        return design
    d.name = design.name + "+channel"
    return d


def run_rc(design, bench, model, w_m, seed, periods=40, **kw):
    """RC on ``design`` as it is (resonant tone terms included): RMS per 600 Hz period of the
    learning run (switched on after the 24 ms lead-in), of the same loop with the table held at
    zero (the feedback alone) and of the learning switched on at LATE_ON, the loop settled (the
    output step long past: not the issue's measure, the table's own level)."""
    n_lead = N_LEAD
    rc = design_repetitive(
        design, 100, harmonic_hz=600.0, model=model, model_error=w_m, rho_max=0.9, **kw
    )
    off = pms.RepetitiveController(
        rc.period, np.zeros_like(rc.taps), lead=rc.lead, ahead=rc.ahead, c_max=rc.c_max
    )
    late = rc.copy()  # switched on once the loop has settled (below)
    out = []
    for ctl, lead_in in ((rc, n_lead), (off, n_lead), (late, LATE_ON)):
        k0 = int(np.ceil(lead_in / (FS / 600)))  # the first whole period after the lead-in
        m = int(np.ceil((k0 + periods) * FS / 600.0)) + TAIL
        # rest counts as inside the travel (as in simulate_closed_loop): a clip to Γ̂'s lower
        # edge would step the command at k = 0, a rail-to-rail start through Ĝ⁻¹F
        r = np.clip(
            sine_with_lead_in(np.arange(m) / FS, 600.0, 10.0, 40.0), *command_limits(design)
        )
        res = simulate_repetitive(bench, design, ctl, r, seed=seed, learn_from=lead_in)
        per = res.rms_per_period(1 / 600.0, n=m - TAIL)[k0 : k0 + periods]
        u = res.u[: m - TAIL]
        a, b = round(k0 * FS / 600), round((k0 + periods) * FS / 600)
        at = np.flatnonzero((u <= design.u_min + 1e-9) | (u >= design.u_max - 1e-9))
        out.append((per, (float(u[a:b].min()), float(u[a:b].max())), at))
    (per, u_scored, at), (per_off, _, _), (per_late, _, _) = out
    return per, per_off, per_late, step_periods(bench, n_lead, periods), rc, u_scored, at


def rel_sigma(row) -> float:
    """The trials' RMS standard error relative to their RMS (pooled, rms_spread)."""
    v, s = np.asarray(row["rms_um"]), np.asarray(row["rms_sigma_um"])
    return float(np.sqrt(np.nanmean((s / v) ** 2)))


def lim(row) -> str:
    """Samples of the run with u on a limit, and until when (ms)."""
    n = row["u_at_limit_samples"]
    return f"{n}<{1e3 * row['u_at_limit_until_s']:.1f}ms" if n else "0"


def spread(row) -> str:
    x = row["repeat_rms_um"]
    return f"{min(x):.4f}-{max(x):.4f}" if x else "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    default = ["paper", *[k for k in pms.benches.named() if k != "paper_like"]]
    default += ["seed100", "seed101", "seed102"]
    ap.add_argument("--benches", nargs="*", default=default)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--figures", type=Path, default=None, help="write each bench's figures here")
    ap.add_argument("--cache", type=Path, default=None, help="keep identified models here")
    ap.add_argument("--no-rc", action="store_true")
    ap.add_argument("--repeat", type=int, default=5, help="rerun the learned command (spread)")
    a = ap.parse_args()
    if a.cache is not None:
        a.cache.mkdir(parents=True, exist_ok=True)
    print(
        f"{'bench':<20} {'scenario':<9} {'tgt':>3} {'trial 1':>7} {'valid':>7} {'mono':<5} "
        f"{'mono±3σ':<7} {'σ/rms':>5} "
        f"{'u settled':<13} {'at lim':>10} {'cpu s':>5} {'rerun min-max':>13}  RMS per trial (µm, measured)"
    )
    rc_rows = []
    for i, name in enumerate(a.benches):
        bench = bench_of(name)
        model, w_m, designs = identified(name, bench, a.cache)
        out = None if a.figures is None else a.figures / name
        rows, _ = learning_rows(
            bench,
            designs,
            FS,
            trials=a.trials,
            seed=100 * i,
            model_error=w_m,
            out_dir=out,
            say=lambda m: None,
            repeat=a.repeat,
        )
        for r in rows:
            print(
                f"{name:<20} {r['scenario']:<9} {r['target']:>3} {r['first_true_rms_um']:7.4f} "
                f"{r['validated_rms_um']:7.4f} {r['monotone']!s:<5} {r['monotone_noise']!s:<7} "
                f"{rel_sigma(r):5.3f} "
                f"[{r['u_min_V']:5.1f},{r['u_max_V']:5.1f}] {lim(r):>10} {r['cpu_s']:5.1f} "
                f"{spread(r):>13}  " + " ".join(f"{x:.3f}" for x in r["rms_um"])
            )
        if not a.no_rc:
            d_rc = rc_design(designs["sine600"], model)
            try:
                row = run_rc(d_rc, bench, model, w_m, 2000 + i)
                plain = None
                if d_rc is not designs["sine600"]:  # the same without the channel, beside it
                    plain = run_rc(designs["sine600"], bench, model, w_m, 2000 + i)[0]
                rc_rows.append((name, *row, plain))
            except pms.InvalidArgument as exc:
                rc_rows.append((name, None, exc))
    if rc_rows:
        print(
            "\n## repetitive control, sine600 (N = 100 = 3 periods), RMS of r − y (true) per period"
            "\n   (mean 31-40: the issue's measure; 'w/o step': the same without the periods an"
            f" output step touches, its own and the {STEP_PERIODS - 1} after; 'table off': the same"
            " loop, table held at 0; 'on at 0.25s': the learning switched on once the loop has"
            " settled, the output step long past, periods 31-40 after that)"
        )
        print(
            f"{'bench':<20} {'lead':>4} {'p1':>7} {'p10':>7} {'p20':>7} {'p40':>7} "
            f"{'mean 31-40':>10} {'w/o step':>8} {'table off':>9} {'on at 0.25s':>11} {'step in':>8} "
            f"{'trips':>5} {'channel':>7} {'w/o chan':>8}"
            "  u periods 1-40  at limit"
        )
        for name, *row in rc_rows:
            if row[0] is None:
                print(f"{name:<20} not designed: {row[1]}")
                continue
            per, per_off, per_late, touched, rc, (ulo, uhi), at, plain = row
            chan = "-" if plain is None else f"{np.mean(plain[30:40]):.4f}"
            at_s = f"{at.size}<{1e3 * (at[-1] + 1) / FS:.1f}ms" if at.size else "0"
            pick = [per[j] for j in (0, 9, 19, len(per) - 1)]
            keep = [j for j in range(30, 40) if j not in touched]
            free = f"{np.mean(per[keep]):8.4f}" if keep else f"{'-':>8}"
            at = f"{min(touched) + 1}-{max(touched) + 1}" if touched else "-"
            print(
                f"{name:<20} {rc.lead:4d} "
                + " ".join(f"{x:7.4f}" for x in pick)
                + f" {np.mean(per[30:40]):10.4f} {free} {np.mean(per_off[30:40]):9.4f}"
                + f" {np.mean(per_late[30:40]):11.4f} {at:>8}"
                + f" {rc.trips:5d} {'yes' if plain is not None else 'no':>7} {chan:>8}"
                + f"  [{ulo:5.1f},{uhi:5.1f}]  {at_s}"
            )


if __name__ == "__main__":
    main()
