"""cislunar-tasking: closed-loop predictive sensor tasking in the Earth-Moon CR3BP.

Importing the package pins the BLAS kernels (see :mod:`sim.blas`) before numpy is first loaded, so one
config and seed give byte-identical results on every x86-64 machine.
"""

from sim.blas import pin_openblas_kernels

pin_openblas_kernels()
