"""The shipped graph files (package data): `plateflow run graphs/NAME.yaml` finds them from any folder."""
