"""The problem language: `.mydsl` files parsed (lark) into a validated problem model, with
one-line errors at file, line and column; the original tool's earlier dialects too."""

from kanoa import lazy_face

__getattr__, __all__ = lazy_face(
    __name__,
    {
        "parser": (
            "MAX_INPUT_BYTES",
            "parse",
            "parse_file",
            "parse_tree",
            "read_source",
            "read_tree",
        ),
        "validation": ("validate",),
    },
)
