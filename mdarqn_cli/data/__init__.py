"""Data: interaction logs (MCAP), replay memory, augmentation plan, importers (DESIGN.md section 5)."""
