"""The problem language: `.mydsl` files parsed (lark) into a validated problem model, with
one-line errors at file, line and column; the original tool's earlier dialects too.

The names below are the package's public face; each is loaded from its module when first
used, so that importing one part does not load the libraries of another."""

from kanoa import lazy_face

__getattr__, __all__ = lazy_face(
    __name__,
    {
        "parser": ("parse", "parse_file", "parse_tree", "read_tree"),
        "validation": ("validate",),
    },
)
