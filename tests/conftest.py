"""Test-session setup: import the package first, so its BLAS pin (sim.blas) applies before any test
module loads numpy, exactly as in the `cislunar` command."""

import sim  # noqa: F401
