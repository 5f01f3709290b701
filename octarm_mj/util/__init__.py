"""Utilities below every layer: argument checks shared by the numeric modules
(:mod:`.validation`), the signal handling of long runs (:mod:`.interrupt`), the offscreen
GL backend's choice before mujoco is imported (:mod:`.gl`), a numba cache folder where
none could be written (:mod:`.cache`), compiled functions handed
to compiled callers as first-class arguments (:mod:`.compiled`), and output folders as
transactions: a lock, a manifest of a run's files, atomic writes (:mod:`.outputs`).

Owns nothing of the arm. It may import no other part of the package.
"""
