"""Plain-NumPy twins of the Rust core's numerics, one module per Rust file.

They state the maths the core computes, as functions and small classes with explicit
parameters (in the manner of filterpy), readable, unoptimised and with no dependency
beyond NumPy; the tests compose them beside the core's classes and compare tick by tick.
The core's supervisory machinery (validation, packets, guard, watchdog, health checks) is
not twinned: it is tested in Rust.
"""

from __future__ import annotations

from . import controllers, delay_observer, ieaob, kalman, pade

__all__ = ["controllers", "delay_observer", "ieaob", "kalman", "pade"]
