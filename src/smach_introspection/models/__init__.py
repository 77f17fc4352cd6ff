"""Time-series models of skills: sticky HDP-HMM, sticky HDP-VAR(r)-HMM (blocked Gibbs
sampling), a parametric GaussianHMM baseline, and O(1)-per-sample online filters."""
from .base import HMMBase
from .emissions import EmissionParams, MNIWPrior, prior_from_data
from .online import FilterBank, FilterStep, OnlineFilter
from .sticky_hdp import StickyHDPHMM, StickyHDPVARHMM

__all__ = ["EmissionParams", "FilterBank", "FilterStep", "HMMBase", "MNIWPrior",
           "OnlineFilter", "StickyHDPHMM", "StickyHDPVARHMM", "prior_from_data"]
