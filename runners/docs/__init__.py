"""plateflow.runners.docs: what is written from the code for a reader.

    diagram           a graph's block diagram as Graphviz DOT or Mermaid (`plateflow draw`)
    reference_pages   the documentation's reference pages: block types, the Python API, the CLI
"""
