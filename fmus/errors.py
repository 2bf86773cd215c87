"""Exceptions of the FMU toolchain."""


class FmuBuildError(RuntimeError):
    """Building an FMU failed: a bad variable table or a compiler error.

    The message names the model and quotes the compiler's stderr or the
    offending table entry.
    """
