"""MkDocs hook: the reference pages (block types, the Python API, the CLI), generated from the code at build time."""

from mkdocs.structure.files import File


def on_files(files, config):
    from plateflow.runners.reference import PAGES

    for name, page in PAGES.items():
        files.append(File.generated(config, f"reference/{name}", content=page()))
    return files
