"""Errors raised by fhm.

Every error a user can cause (bad arrays, broken or foreign files, absurd counts) is an
:class:`FhmError`. Its message names where the problem is - file, prim, attribute and index
when they are known - so that the CLI can print it as ``error: <message>`` and exit with
status 2 instead of showing a traceback.
"""

from __future__ import annotations

__all__ = [
    "FhmError",
    "ValidationError",
    "LimitError",
    "FileFormatError",
    "SchemaVersionError",
    "FhmWarning",
]


class FhmError(Exception):
    """Base class of every user-facing fhm error.

    Parameters
    ----------
    message
        What is wrong (and, where possible, how to fix it).
    file, prim, attribute, index
        Where it is wrong. Each is optional; the ones given are prefixed to the message as
        ``file: </prim>: attribute[index]: message``.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        prim: str | None = None,
        attribute: str | None = None,
        index: int | tuple[int, ...] | None = None,
    ) -> None:
        self.message = message
        self.file = None if file is None else str(file)
        self.prim = prim
        self.attribute = attribute
        self.index = index
        super().__init__(self._format())

    def _format(self) -> str:
        where = []
        if self.file is not None:
            where.append(self.file)
        if self.prim is not None:
            where.append(f"<{self.prim}>")
        if self.attribute is not None:
            attr = f"attribute '{self.attribute}'"
            if self.index is not None:
                idx = self.index if isinstance(self.index, tuple) else (self.index,)
                attr += "[" + ", ".join(str(int(i)) for i in idx) + "]"
            where.append(attr)
        elif self.index is not None:
            where.append(f"index {self.index}")
        return ": ".join([*where, self.message])

    def located(self, *, file=None, prim=None, attribute=None, index=None) -> FhmError:
        """A copy of this error with missing location fields filled in."""
        return type(self)(
            self.message,
            file=self.file if self.file is not None else file,
            prim=self.prim if self.prim is not None else prim,
            attribute=self.attribute if self.attribute is not None else attribute,
            index=self.index if self.index is not None else index,
        )


class ValidationError(FhmError, ValueError):
    """Arrays or values that do not satisfy the data model (shape, dtype, range, NaN)."""


class LimitError(ValidationError):
    """A count so large it would exhaust memory; raised before anything is allocated."""


class FileFormatError(FhmError):
    """A file that cannot be read, is not USD, or does not hold hair fhm understands."""


class SchemaVersionError(FileFormatError):
    """A native fhm file written with a schema version this fhm does not know."""



class FhmWarning(UserWarning):
    """Something fhm read or did that works but deserves a look (USD's complaints about a file it
    read anyway). The CLI prints each as one line ``warning: <message>``; ``-q`` hides them."""
