"""The runner's files: output files and folders that appear whole or not at all (`output`),
and the readers and writers of its inputs and records: events (`events`), reference fronts
(`fronts`), YAML with positions (`yaml_file`), best-known fronts (`best_known`), a sweep's
output folder (`sweep_folder`), and the problem and orders files the commands read
(`problem_file`, `orders_file`). Each module is imported where it is needed; the names here
are the output files'."""

from runner.files.output import (
    OutputFolder,
    OutputKind,
    check_output,
    read_input,
    replacing,
    umask,
    write_text,
)

__all__ = [
    "OutputFolder",
    "OutputKind",
    "check_output",
    "read_input",
    "replacing",
    "umask",
    "write_text",
]
