"""The campaign protocol: run directory, stage engine, locking, fingerprints (DESIGN.md section 3)."""
