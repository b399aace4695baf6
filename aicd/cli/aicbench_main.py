"""``aicbench``: offline studies and benchmarks. Each subcommand lives in ``aicd.bench``.

A bench module provides ``add_arguments(parser)`` and ``run(args) -> int``; it is
imported only when its subcommand runs, so ``--help`` stays fast.
"""

from __future__ import annotations

from collections.abc import Sequence

from aicd.cli.lazy import dispatch

#: subcommand -> (module in aicd.bench, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "calibrate": ("calibrate", "measure the plant's calibration fingerprints against the source"),
    "fit": ("fit", "fit the plant parameters to the fingerprints (writes a preset)"),
    "tune-yt": ("tune_yt", "choose the Yang & Tomizuka laws' free parameters on the model"),
    "sim-speed": ("sim_speed", "simulated plant speed against scipy solve_ivp"),
    "lugre": ("lugre", "the LuGre element on the classic Canudas de Wit experiments"),
    "loop": ("loop", "real-time sampling loop latency against cyclictest"),
    "virtual-speed": ("virtual_speed", "engine + controllers in virtual time, x real time"),
    "study": ("study", "the settling-time study of chapter 5"),
    "evolution": ("evolution", "the repetitive-trajectory parameter evolution experiment"),
    "response": ("response", "one step response, plotted like figures 28-37"),
    "oracle": ("oracle", "AIC against the impulsive limit (the oracle) on a paired trajectory"),
    "axes": ("axes", "a second axis: one engine process per axis or one loop over both"),
    "hybrid-sweep": ("hybrid_sweep", "the hybrid law's hand-over band against settling time"),
}


def main(argv: Sequence[str] | None = None) -> int:
    return dispatch(
        "aicbench",
        "aicd offline studies and benchmarks (virtual time).",
        "aicd.bench",
        SUBCOMMANDS,
        argv,
    )


if __name__ == "__main__":
    raise SystemExit(main())
