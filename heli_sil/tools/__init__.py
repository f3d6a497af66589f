"""What a user runs: the command line, the orchestrator that starts graphs, benchmarks."""
