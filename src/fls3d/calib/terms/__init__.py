"""The losses of the registry, one module each (each defines its function and its ``SPEC``)."""

__all__: list[str] = []
