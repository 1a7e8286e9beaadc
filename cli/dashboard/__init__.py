"""The live dashboard: ``store`` (bus and status, under a lock) -> ``render`` (pure) -> ``live`` (rich Live)."""
