"""Nsight Compute driver: a few hundred substeps of dem_throughput's dense layer on CUDA.

    ncu -k regex:dem_substep --launch-skip 250 --launch-count 1 python3 benchmarks/ncu_substep.py N [--max-registers R]
"""
import sys

sys.path.insert(0, "benchmarks")
import warp as wp  # noqa: E402

import warpflow.stepper  # noqa: E402
from dem_throughput import Simulation, dense_layer  # noqa: E402

n = int(sys.argv[1])
if "--max-registers" in sys.argv:
    warpflow.stepper.CUDA_MAX_REGISTERS = int(sys.argv[sys.argv.index("--max-registers") + 1])
sim = Simulation(dense_layer(n), device="cuda:0")
sim.run(steps=400)
wp.synchronize()
