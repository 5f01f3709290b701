"""The command lines: one episode (:mod:`.run`), a sweep (:mod:`.sweep`), the benchmark
(:mod:`.bench`, :mod:`.bench_loop`) and the gains table (:mod:`.gains_table`). They are
run as ``python -m octarm_mj.run`` (``.sweep``, ``.bench``, ``.gains_table``).

The top floor: may import every layer.
"""
