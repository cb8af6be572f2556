"""Not a package: this folder is the plateflow repository, and the package is plateflow/ inside it.

Python reads this file only when the folder that holds the clone is on sys.path and the clone
itself is named plateflow (`python -m plateflow` or `import plateflow` from that parent folder):
then `plateflow` would be this folder, with nothing in it, and fail far from here. It stops at
once instead, saying so.
"""

if __name__ == "plateflow":  # (pytest, which imports every folder with an __init__.py, names it otherwise)
    raise ImportError(
        f"'import plateflow' found the repository folder {__path__[0]} (a clone named plateflow, imported from the "
        "folder above it), not the package inside it: run from another folder, or from the repository itself, "
        "after `pip install -e .`")
