"""MkDocs hook: the site's build fails when a reference page in docs/reference is not what the code gives."""

from pathlib import Path


def on_pre_build(config):
    from mkdocs.exceptions import PluginError

    from plateflow.runners.docs.reference_pages import stale

    old = stale(Path(config["docs_dir"]) / "reference")
    if old:
        raise PluginError(f"docs/reference/{', '.join(old)}: not what the code gives now; write them again with "
                          "`python -m plateflow.runners.docs.reference_pages`")
