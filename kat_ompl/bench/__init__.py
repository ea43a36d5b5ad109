"""``kat bench``: OMPL benchmarks of KAT and OMPL's planners on scene files.

Each (scene, planner, run) is one ``ompl.tools.Benchmark`` run of count 1 in
a fresh Python process (:mod:`.runner`), so OMPL's ``RNG.setSeed(seed + run)``
makes it reproducible and a crash costs one run. Runs go to local processes or
to a Dask cluster in shards (:mod:`.sweep`); every finished run is kept as one
JSON file, so an interrupted sweep resumes. At the end the runs' OMPL logs are
merged into one log per scene (:mod:`.logs`), turned into a Planner Arena
database by OMPL's own ``readBenchmarkLog`` plus tables of what OMPL does not
record (:mod:`.database`), and summarized as CSV, Markdown and plots
(:mod:`.report`). See ``docs/benchmarking.md``.

The package has no import-time side effects and imports no plotting or
cluster library until they are used.
"""
