# Benchmarks live in benchmarks/ and record their figures in benchmarks/README.md.
