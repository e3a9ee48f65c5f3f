"""
The one registry of the laws' kernel numbers.

A law's ``KIND`` (``laws/base.py``) selects its compiled reset and compute kernels in the
dispatcher of ``laws/kernels.py``; both read the numbers from here.
"""

FL_FLUX_SUM = 0
FL_FLUX_PRODUCT = 1
BACKSTEPPING = 2
DIGITAL_INVERSION = 3
CLF_PRALY = 4
CLF_SONTAG = 5
EXPLICIT_FL = 6
PID = 7
