"""Backends by name: handqp's own "goldfarb-idnani", "daqp", "proxsuite", "osqp"
natively, any other qpsolvers name."""

from __future__ import annotations

import importlib.util

from handqp.errors import SolverNotFound
from handqp.solvers.backend import QPBackend

__all__ = ["NATIVE_BACKENDS", "available_backends", "get_backend"]

NATIVE_BACKENDS = {
    "goldfarb-idnani": "numba",
    "daqp": "daqp",
    "osqp": "osqp",
    "proxsuite": "proxsuite",
}
"""Native backend name -> Python package it needs ("goldfarb-idnani" is handqp's own,
compiled by numba, a dependency of handqp)."""

_PIP_NAMES = {
    "clarabel": "clarabel",
    "cvxopt": "cvxopt",
    "daqp": "daqp",
    "ecos": "ecos",
    "goldfarb-idnani": "numba",
    "gurobi": "gurobipy",
    "highs": "highspy",
    "hpipm": "hpipm_python",
    "mosek": "mosek",
    "osqp": "osqp",
    "piqp": "piqp",
    "proxqp": "proxsuite",
    "proxsuite": "proxsuite",
    "qpalm": "qpalm",
    "qpoases": "qpoases",
    "qpswift": "qpSWIFT",
    "quadprog": "quadprog",
    "scs": "scs",
}


def _qpsolvers_installed() -> list[str]:
    try:
        import qpsolvers
    except ImportError:
        return []
    return sorted(qpsolvers.available_solvers)


def _qpsolvers_known() -> list[str]:
    names = set(_PIP_NAMES) - set(NATIVE_BACKENDS)
    try:
        import qpsolvers
    except ImportError:
        return sorted(names)
    names |= {n[: -len("_solve_qp")] for n in dir(qpsolvers) if n.endswith("_solve_qp")}
    return sorted(names)


def available_backends() -> list[str]:
    """Names of the installed backends: the native ones first, then qpsolvers'."""
    native = [n for n, pkg in NATIVE_BACKENDS.items() if importlib.util.find_spec(pkg)]
    others = [n for n in _qpsolvers_installed() if n not in native]
    return native + others


def get_backend(name: str, **settings: object) -> QPBackend:
    """Return a new backend by name; settings go to its constructor.

    Raises:
        SolverNotFound: unknown name (the message lists valid ones) or a missing
            package (the message names the pip command).
    """
    if not isinstance(name, str):
        raise SolverNotFound(f"solver name must be a string, got {name!r}")
    known = sorted(set(NATIVE_BACKENDS) | set(_qpsolvers_known()))
    if name not in known:
        raise SolverNotFound(
            f"unknown QP solver {name!r}; installed: {', '.join(available_backends())}; "
            f"known: {', '.join(known)}"
        )
    if name in NATIVE_BACKENDS:
        if importlib.util.find_spec(NATIVE_BACKENDS[name]) is None:
            raise SolverNotFound(
                f"QP solver {name!r} is not installed: pip install {_PIP_NAMES[name]}"
            )
        if name == "goldfarb-idnani":
            from handqp.solvers.goldfarb_idnani import GoldfarbIdnaniBackend

            return GoldfarbIdnaniBackend(**settings)  # type: ignore[arg-type]
        if name == "daqp":
            from handqp.solvers.daqp_backend import DaqpBackend

            return DaqpBackend(**settings)  # type: ignore[arg-type]
        if name == "osqp":
            from handqp.solvers.osqp_backend import OsqpBackend

            return OsqpBackend(**settings)  # type: ignore[arg-type]
        from handqp.solvers.proxsuite_backend import ProxsuiteBackend

        return ProxsuiteBackend(**settings)  # type: ignore[arg-type]
    if name not in _qpsolvers_installed():
        pip = _PIP_NAMES.get(name, f"qpsolvers[{name}]")
        raise SolverNotFound(f"QP solver {name!r} is not installed: pip install {pip}")
    from handqp.solvers.qpsolvers_backend import QpsolversBackend

    return QpsolversBackend(name, **settings)
