"""The controller stages of docs/pipeline.md and generic discrete-time control blocks."""
