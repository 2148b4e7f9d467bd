"""Contact-patch physics: brush and LuGre-brush tyre models (Romano et al., VSD 2024).

Submodules
----------
params       parameter sets and the paper's presets
pressure     vertical pressure distributions
inputs       slip/spin/speed inputs as functions of travelled distance
distributed  PDE solvers (the reference)
analytic     closed-form solutions
steady       steady-state characteristics
"""

from .inputs import SlipInputs
from .params import BrushParams, LuGreParams
from .solution import TyreSolution

__all__ = ["BrushParams", "LuGreParams", "SlipInputs", "TyreSolution"]
