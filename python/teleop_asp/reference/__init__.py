"""Plain-NumPy twins of the Rust core's numerics, one module per Rust file.

They are the references the Rust core is tested against: readable, unoptimised, and with
no dependency beyond NumPy.
"""

from __future__ import annotations

from . import delay_observer, ieaob, kalman, pade

__all__ = ["delay_observer", "ieaob", "kalman", "pade"]
