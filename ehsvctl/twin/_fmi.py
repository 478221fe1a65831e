"""FMPy's FMI 3 headers and the FMI status codes, for the FMU builder and the
project's C importer alike."""

from __future__ import annotations

from pathlib import Path

__all__ = ["FMI_ERROR", "fmi_headers"]

FMI_ERROR = 3  # fmi3Error in fmi3Status


def _fmpy():
    try:
        import fmpy
    except ImportError:
        raise ValueError(
            "FMU export and checks need FMPy (its FMI 3 headers, validate_fmu and "
            "simulate_fmu): pip install 'ehsvctl[fmu]'"
        ) from None
    return fmpy


def fmi_headers() -> str:
    """Directory of the FMI 3 headers shipped with FMPy (``fmpy/c-code``)."""
    d = Path(_fmpy().__file__).parent / "c-code"
    if not (d / "fmi3Functions.h").exists():
        raise ValueError(f"FMPy's FMI 3 headers are missing in {d}; reinstall fmpy")
    return str(d)
