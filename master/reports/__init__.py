"""Results rendered for people: a run's report and plots, a Monte Carlo campaign's report."""
