"""Batched eigenvalues of small real non-symmetric matrices, vectorised in plain jnp."""

from jifem.eig.condition import gap_error_bound as gap_error_bound
from jifem.eig.gap import min_gap as min_gap
from jifem.eig.gap import pair_sq_distances as pair_sq_distances
from jifem.eig.kernel import METHODS as METHODS
from jifem.eig.kernel import eigvals as eigvals
from jifem.eig.kernel import eigvals_lapack as eigvals_lapack
