"""Offline synthesis (paper Sec. IV-B).

* :mod:`etcgen.synthesis.augmented` - augmented tracking system, constraints, P, T^0, one-step
  sets H_i and their projections (eqs. 19-30).
* :mod:`etcgen.synthesis.invariant` - the certified control-invariant set X^I and H_i^0
  (eqs. 26-33).
"""
