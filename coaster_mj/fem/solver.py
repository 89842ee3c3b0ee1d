"""Sparse direct solvers for the SPD reduced stiffness: one factorisation, many right-hand sides.

Measured on this machine (scripts/bench_fem.py; issue 4 quotes SuperLU 24 s for 85 k DOFs and
PARDISO 13 s): PARDISO (Intel MKL through pypardiso) is the default. We call it with matrix
type 2 (real symmetric positive definite: Cholesky on the upper triangle), which halves the
work of the pypardiso default (type 11, general LU). A singular stiffness is caught by the
residual check of the static solve. SuperLU (scipy) is the portable fallback.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from coaster_mj.errors import CoasterError

SINGULAR_MSG = ("the reduced stiffness matrix is singular or not positive definite: the constraints "
                "leave a rigid-body mode or part of the mesh is disconnected")


class Factorization:
    """``Factorization(K, method).solve(B)`` with B (n,) or (n, m)."""

    def __init__(self, K: sp.spmatrix, method: str = "auto"):
        K = sp.csr_matrix(K)
        self.n = K.shape[0]
        if method == "auto":
            method = "pardiso" if _have_pardiso() else "superlu"
        self.method = method
        if method == "pardiso":
            import pypardiso

            self._A = sp.triu(K, format="csr")
            self._A.sort_indices()
            self._solver = pypardiso.PyPardisoSolver(mtype=2)
            # own iparm set with METIS nested dissection and no iterative refinement: the default
            # set (iparm(1) = 0) solves 51 right-hand sides 5x slower at the same residual (1e-11,
            # measured by scripts/bench_fem.py's solver comparison)
            self._solver.set_iparm(1, 1)
            self._solver.set_iparm(2, 2)
            try:
                self._solver.factorize(self._A)
            except pypardiso.pardiso_wrapper.PyPardisoError as exc:
                raise CoasterError(f"{SINGULAR_MSG} (PARDISO error {exc})") from None
        elif method == "pardiso-lu":        # pypardiso's default, general LU (benchmark only)
            import pypardiso

            self._A = K
            self._solver = pypardiso.PyPardisoSolver()
            self._solver.factorize(self._A)
        elif method == "superlu":
            try:
                self._lu = spla.splu(K.tocsc(), permc_spec="COLAMD")
            except RuntimeError as exc:
                raise CoasterError(f"{SINGULAR_MSG} (SuperLU: {exc})") from None
        else:
            raise CoasterError(f"unknown solver '{method}' (known: auto, pardiso, superlu)")

    def solve(self, B: np.ndarray) -> np.ndarray:
        B = np.asarray(B, dtype=np.float64)
        if self.method.startswith("pardiso"):
            return self._solver.solve(self._A, B)
        return self._lu.solve(B)


def _have_pardiso() -> bool:
    try:
        import pypardiso  # noqa: F401
    except Exception:  # noqa: BLE001 - missing or broken MKL: fall back
        return False
    return True
