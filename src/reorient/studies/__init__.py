"""Studies: benchmarks, reach, sweeps, robustness and the executor that runs their tasks."""
