"""Command-line tools: bringup, bags, experiments, scenarios, benchmarks."""
