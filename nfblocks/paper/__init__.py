"""The paper's section 6: its scenarios as data (:mod:`.scenarios`) and the
report of ``nfblocks paper`` (:mod:`.report`)."""

from . import scenarios
from .report import run_all, evaluate_claims, write_outputs, main

__all__ = ['scenarios', 'run_all', 'evaluate_claims', 'write_outputs', 'main']
