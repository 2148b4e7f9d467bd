"""Benchmark: real-time factor of plant simulation (no controller), ``testbench bench-vehicle``.

The plant (quarter car + tyre) is stepped at a 1 ms period with constant brake torque
for ``duration`` simulated seconds; the real-time factor is simulated time over wall
time (median of ``repeat`` runs).  Lumped and Magic Formula tyres run as one CasADi
``mapaccum`` call (the period map JIT-compiled); the distributed PDE tyre (100 cells)
as a NumPy loop.  Targets (issue 4): >= 50x real time with lumped tyres (quarter car and single track),
>= 1x with the distributed tyre (quarter car).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from tyremodels.distributed_time import DistributedLuGreTyre
from tyremodels.lumped import LumpedLuGre
from tyremodels.magic_formula import MagicFormulaTyre, mf_road
from tyremodels.params import lugre_passenger_car
from vehicle.plant import QuarterCarPlant, SingleTrackPlant
from vehicle.quarter_car import QuarterCar
from vehicle.single_track import SingleTrack

from .bench_distributed import _pin_one_core


def run(out, repeat: int = 5, duration: float = 2.0, log=print) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pin = _pin_one_core()
    veh = QuarterCar()
    cases = {
        "quarter car + lumped LuGre (Case II)": (LumpedLuGre(lugre_passenger_car()), True),
        "quarter car + Magic Formula": (MagicFormulaTyre(mf_road("dry")), True),
        "quarter car + distributed LuGre, 100 cells": (
            DistributedLuGreTyre(lugre_passenger_car(), 100), False),
    }
    rows = []
    for name, (tyre, jit) in cases.items():
        plant = QuarterCarPlant(veh, tyre, 1e-3, jit=jit)
        n = int(round(duration / plant.dt))
        W = np.tile(np.array([[600.0], [0.0], [1.0]]), (1, n))
        x0 = np.concatenate([veh.initial_state(30.0), tyre.initial_state()])
        dur = duration if jit else min(duration, 0.5)
        nn = int(round(dur / plant.dt))
        plant.run_open_loop(x0, W[:, :10])
        ts = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            X = plant.run_open_loop(x0, W[:, :nn])
            ts.append(time.perf_counter() - t0)
        wall = float(np.median(ts))
        rows.append(dict(case=name, simulated_s=dur, wall_s=wall, real_time_factor=dur / wall,
                         final_speed_mps=float(X[1, -1])))
        log(f"[bench-vehicle] {name}: {dur / wall:.1f}x real time ({1e3 * wall:.1f} ms for {dur:g} s)")
    p = lugre_passenger_car()
    st = SingleTrack(LumpedLuGre(p), LumpedLuGre(p))
    plant = SingleTrackPlant(st, 1e-3, jit=True)
    n = int(round(duration / plant.dt))
    W = np.tile(np.array([[0.02], [800.0], [0.0], [1.0]]), (1, n))
    x0 = st.initial_state(30.0)
    plant.run_open_loop(x0, W[:, :10])
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        X = plant.run_open_loop(x0, W)
        ts.append(time.perf_counter() - t0)
    wall = float(np.median(ts))
    rows.append(dict(case="single track + lumped LuGre (Case II) per axle", simulated_s=duration,
                     wall_s=wall, real_time_factor=duration / wall, final_speed_mps=float(X[3, -1])))
    log(f"[bench-vehicle] {rows[-1]['case']}: {duration / wall:.1f}x real time")
    summary = {"pinning": pin, "rows": rows,
               "targets": {"lumped_min_factor": 50.0, "distributed_min_factor": 1.0}}
    summary["targets"]["lumped_met"] = (rows[0]["real_time_factor"] >= 50.0
                                        and rows[3]["real_time_factor"] >= 50.0)
    summary["targets"]["distributed_met"] = rows[2]["real_time_factor"] >= 1.0
    (out / "bench_vehicle.json").write_text(json.dumps(summary, indent=2))
    return summary
