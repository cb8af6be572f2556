"""The shipped study and tuning files (plateflow study studies/NAME.yaml finds them from any folder)."""
