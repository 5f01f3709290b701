"""Utilities below every layer: argument checks shared by the numeric modules
(:mod:`.validation`) and the signal handling of long runs (:mod:`.interrupt`).

Owns nothing of the arm. Imports no other part of the package.
"""
