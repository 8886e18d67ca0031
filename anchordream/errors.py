"""User-facing errors: each one is a single line that says what is wrong and what to do."""


class AnchorDreamError(Exception):
    """An error caused by the user's input or environment; the CLI prints it and exits 2."""

    exit_code = 2


class PluginError(AnchorDreamError):
    """A plugin name that is unknown, duplicated or unavailable."""


class ManifestError(AnchorDreamError):
    """A task manifest that cannot be read or does not validate."""

    def __init__(self, file: str, field: str, message: str, line: int | None = None):
        self.file, self.field, self.message, self.line = file, field, message, line
        where = f"{file}:{line}" if line is not None else file
        loc = f" [{field}]" if field else ""
        super().__init__(f"{where}{loc}: {message}")
