"""Many runs: the fault campaign and the Monte Carlo campaign with its dispersions."""
