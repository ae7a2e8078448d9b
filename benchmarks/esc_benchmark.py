"""Compare NN-ESC, perturbation ESC and a random walk on 2-D test objectives.

NN-ESC appears twice: with the module's default ("nested") reading of eq. 8 and with the
paper's printed sum u = (u_1 + u_2, u_2 + u_3) (``NnEscParams(output_form="paper")``), on the
same starts and noise.

Closed loop x' = u sampled at 10 Hz for a fixed budget (default the recognition protocol's
30 s) from seeded random starts; success = the noiseless objective reaches 95 % of its
maximum within the budget. Prints one table (success rate and median time to 95 % per
method and objective) and the per-step cost of each core and of the LeafSystems inside a
Drake Simulator.

    .venv/bin/python benchmarks/esc_benchmark.py --seed 0 --runs 20
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from av_drake.control import _testfunctions as tf
from av_drake.control.nn_esc import NnEsc, NnEscCore, NnEscParams
from av_drake.control.perturbation_esc import (
    PerturbationEsc,
    PerturbationEscCore,
    PerturbationEscParams,
)

PERIOD = 0.1


class RandomWalk:
    """Moves at speed U with a heading that diffuses (1 rad/sqrt(s)); ignores f."""

    def __init__(self, speed: float, seed: int):
        self._speed = speed
        self._rng = np.random.default_rng(seed)
        self._heading = self._rng.uniform(0.0, 2.0 * np.pi)

    def step(self, f: float) -> np.ndarray:
        self._heading += self._rng.normal(0.0, np.sqrt(PERIOD))
        return self._speed * np.array([np.cos(self._heading), np.sin(self._heading)])


@dataclasses.dataclass(frozen=True)
class Case:
    name: str
    fn: tf.Bumps
    noise: float
    start_radius: float


def _cases() -> list[Case]:
    uni = tf.unimodal()
    return [
        Case("unimodal", uni, 0.02, 2.0 * uni.widths[0]),
        Case("multimodal", tf.multimodal(), 0.02, 0.2),
        Case("noisy (+-0.06)", uni, 0.06, 2.0 * uni.widths[0]),
        Case("shallow local", tf.shallow_local(), 0.02, 0.0),
    ]


def _controllers():
    return {
        "NN-ESC": lambda seed: NnEscCore(NnEscParams(), PERIOD),
        "NN-ESC, paper eq. 8": lambda seed: NnEscCore(NnEscParams(output_form="paper"), PERIOD),
        "perturbation ESC": lambda seed: PerturbationEscCore(PerturbationEscParams(), PERIOD),
        "random walk": lambda seed: RandomWalk(NnEscParams().U, seed),
    }


def _time_to_95(case: Case, make, seed: int, duration: float, fraction: float = 0.95) -> float | None:
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0.0, 2.0 * np.pi)
    # Starts on a circle around the global maximum (or on the local bump for that case).
    center = case.fn.argmax if case.start_radius > 0 else case.fn.centers[0]
    x0 = center + case.start_radius * np.array([np.cos(angle), np.sin(angle)])
    controller = make(seed)
    xs = tf.closed_loop(controller.step, case.fn, x0, period_sec=PERIOD,
                        duration_sec=duration, noise=case.noise, seed=seed + 7919)
    values = np.array([case.fn(x) for x in xs])
    hit = np.flatnonzero(values >= fraction * case.fn.max_value)
    return float(hit[0] * PERIOD) if hit.size else None


class _Plant(LeafSystem):
    """x' = u (discrete at PERIOD) with output f(x)."""

    def __init__(self, fn):
        super().__init__()
        self._fn = fn
        self._u = self.DeclareVectorInputPort(name="velocity", size=2)
        self._x = self.DeclareDiscreteState(np.array([0.1, 0.1]))
        self.DeclarePeriodicDiscreteUpdateEvent(PERIOD, 0.0, self._update)
        self.DeclareVectorOutputPort("objective", 1, self._calc,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, state):
        x = context.get_discrete_state(self._x).get_value()
        state.get_mutable_vector(self._x).SetFromVector(x + PERIOD * self._u.Eval(context))

    def _calc(self, context, output: BasicVector):
        output.SetAtIndex(0, self._fn(context.get_discrete_state(self._x).get_value()))


def _core_cost_us(make, steps: int = 20000) -> float:
    core = make(0)
    fs = np.random.default_rng(0).uniform(0.0, 1.0, steps)
    start = time.perf_counter()
    for f in fs:
        core.step(f)
    return (time.perf_counter() - start) / steps * 1e6


def _system_cost_us(system, plant_only: bool = False, sim_sec: float = 200.0) -> float:
    builder = DiagramBuilder()
    plant = builder.AddSystem(_Plant(tf.unimodal()))
    if not plant_only:
        dut = builder.AddSystem(system)
        builder.Connect(plant.get_output_port(0), dut.GetInputPort("objective"))
        builder.Connect(dut.GetOutputPort("velocity"), plant.get_input_port(0))
    else:
        src = builder.AddSystem(ConstantVectorSource([0.0, 0.0]))
        builder.Connect(src.get_output_port(0), plant.get_input_port(0))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(sim_sec)
    return (time.perf_counter() - start) / (sim_sec / PERIOD) * 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--runs", type=int, default=20, help="starts per objective")
    parser.add_argument("--duration", type=float, default=30.0, help="budget per run (s)")
    parser.add_argument("--fraction", type=float, default=0.95,
                        help="success = the objective reaches this fraction of its maximum "
                             "(the NN-ESC's hysteresis keeps it within about delta1 = 0.08 of the peak)")
    args = parser.parse_args(argv)
    if not 0 < args.fraction <= 1:
        parser.error(f"--fraction must be in (0, 1], got {args.fraction}")
    if args.runs < 1 or args.duration <= 0:
        parser.error(f"need --runs >= 1 and --duration > 0, got {args.runs}, {args.duration}")

    controllers = _controllers()
    print(f"success: objective >= {args.fraction:g} x maximum; "
          f"budget {args.duration:.0f} s, {args.runs} runs per cell, seeds {args.seed}.."
          f"{args.seed + args.runs - 1}, sample period {PERIOD} s, speed U = {NnEscParams().U} m/s")
    header = f"{'objective':<16}" + "".join(f"| {name:^26}" for name in controllers)
    print(header)
    label = f"median t{100 * args.fraction:.0f} [s]"
    print(f"{'':<16}" + "".join(f"| {'success':>8} {label:>16} " for _ in controllers))
    print("-" * len(header))
    for case in _cases():
        row = f"{case.name:<16}"
        for make in controllers.values():
            times = [_time_to_95(case, make, args.seed + i, args.duration, args.fraction)
                     for i in range(args.runs)]
            ok = [t for t in times if t is not None]
            median = f"{np.median(ok):.1f}" if ok else "-"
            row += f"| {len(ok) / len(times):>7.0%} {median:>16} "
        print(row)

    print("\nper-step cost")
    for name, make in controllers.items():
        print(f"  {name + ' core':<28} {_core_cost_us(make):8.1f} us/step")
    plant = _system_cost_us(None, plant_only=True)
    print(f"  {'plant alone (Simulator)':<28} {plant:8.1f} us/step")
    for name, system in (("NnEsc", NnEsc(NnEscParams(), period_sec=PERIOD)),
                         ("PerturbationEsc", PerturbationEsc(PerturbationEscParams(), period_sec=PERIOD))):
        total = _system_cost_us(system)
        print(f"  {name + ' + plant (Simulator)':<28} {total:8.1f} us/step "
              f"({total - plant:.1f} us for the controller)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
