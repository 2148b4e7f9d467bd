"""Contact-patch physics: brush and LuGre-brush tyre models (Romano et al., VSD 2024).

Submodules
----------
params       parameter sets and the paper's presets
pressure     vertical pressure distributions
inputs       slip/spin/speed inputs as functions of travelled distance
distributed  PDE solvers (the reference)
analytic     closed-form solutions
steady       steady-state characteristics
lumped       lumped LuGre models with carcass compliance (Eqs. 56-67)
magic_formula  Magic Formula with relaxation length (baseline)
algebraic    the steady brush model as an algebraic tyre
interface    the time-domain tyre interface: contact inputs, ZOH step, CasADi functions
backend      the NumPy / CasADi operations shim
distributed_time  the distributed LuGre tyre advanced in time (reference plant)
"""

from .inputs import SlipInputs
from .params import BrushParams, LuGreParams
from .solution import TyreSolution

__all__ = ["BrushParams", "LuGreParams", "SlipInputs", "TyreSolution"]
