"""Write a notebook from a list of ``("md" | "code", text)`` cells, with no outputs and
stable cell ids (regenerating gives the same file byte for byte). Used by ``make_0*.py``."""

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook


def build(cells):
    """Return the notebook object for ``cells``."""
    out = []
    for i, (kind, text) in enumerate(cells):
        text = text.strip("\n")
        cell = new_markdown_cell(text) if kind == "md" else new_code_cell(text)
        cell.id = f"cell-{i:02d}"
        out.append(cell)
    nb = new_notebook(cells=out)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    return nb


def write(cells, path):
    """Validate and write the notebook of ``cells`` to ``path``."""
    nb = build(cells)
    nbformat.validate(nb)
    nbformat.write(nb, path)
    print(f"wrote {path}")
