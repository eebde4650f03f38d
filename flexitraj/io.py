"""Saving and loading results: the former name of :mod:`flexitraj.results`.

``flexitraj.io`` *is* the :mod:`flexitraj.results` package (atomic store, array
schemas, provenance, saved objects, run bundle) under its former name, so that
``from flexitraj import io`` and ``flexitraj.io.save`` keep working.
"""
import sys

from . import results

sys.modules[__name__] = results
