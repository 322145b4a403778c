"""Experiments as the papers report them: navigation trials, the demo, the trajectory metrics,
benchmarks, fault and soak runs, reports, real-frame scoring and process replay."""
