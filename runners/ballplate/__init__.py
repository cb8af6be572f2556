"""The ball-on-plate application: a closed-loop run's recorder, its metrics and its plots."""
