"""Event-driven molecular dynamics (EDMD) of inelastic hard-sphere mixtures.

>>> from granmix import Mixture, WhiteNoise
>>> from granmix.md import simulate
>>> mix = Mixture.binary(2.0, restitution=0.9, packing=0.2)
>>> res = simulate(mix, WhiteNoise(), particles=4000)
>>> res.temperature_ratio, res.chi_measured  # doctest: +SKIP

The real hard-sphere dynamics, beside the kinetic theory
(:mod:`granmix.theory`) and DSMC (:mod:`granmix.dsmc`): no molecular chaos,
no formula for chi_ij.  See docs/md.md.
"""

from granmix.md._engine import Config, Replica
from granmix.md._run import (DEFAULT_BURN_IN, DEFAULT_STEP, HOMOGENEITY_LIMIT, MDResult,
                             MDRunInfo, Structure, TC_LIMIT, default_kicks, simulate)

#: the supported names (tests/test_public_api.py pins them); ``Config``, ``Replica``
#: and the modules are internal
__all__ = ["simulate", "MDResult", "MDRunInfo", "Structure", "DEFAULT_BURN_IN", "DEFAULT_STEP",
           "HOMOGENEITY_LIMIT", "TC_LIMIT", "default_kicks"]
