"""Identification: a model graph's parameters fitted to a recording: the file (spec), the session on
the model's grid (session), the staged fit (fit), evaluations that reuse unchanged blocks (reuse), plots."""
