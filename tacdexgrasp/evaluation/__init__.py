"""Evaluation: the paper's bench (`bench`: its episodes, `tables`, `plots`, the resume `rows`),
the episodes of one object and seed sharing their start (`shared_approach`), and the sensor
fault bench (`fault_bench`). Parameter sweeps (`tacdexgrasp.sweep`), the benchmarks that time
the code (`tacdexgrasp.perf`) and the what-if replay (`tacdexgrasp.whatif`) sit beside it."""
