"""polestudy: the comparison-study harness (registry, run protocol, sweeps, reports, CLI)."""
