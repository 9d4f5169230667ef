"""The laws of the comparison controllers (``crates/teleop-core/src/control/baselines``) as
plain functions: :mod:`.cdob` (A2), :mod:`.rbfnn` (A3), :mod:`.wave`, :mod:`.tdpa`, and the
observers and filters they share, :mod:`.filters`. ``tests/test_baselines_twin.py``
composes them into each side and compares them with the Rust controllers."""
