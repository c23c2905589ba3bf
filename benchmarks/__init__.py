"""Hand-run benchmarks, not part of `dvc repro`: each module but common is a command run from the
repository root as `python -m benchmarks.<name>`; it prints a table and writes its JSON under
reports/benchmarks/ (what the report's performance section reads)."""
