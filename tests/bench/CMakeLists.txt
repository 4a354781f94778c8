# Benchmark programs: built with the tests, run by hand (figures in README.md).
