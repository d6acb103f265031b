"""The link layer's one error type: a setting or connection string the link cannot use."""

from __future__ import annotations


class LinkError(ValueError):
    """A connection string or setting the link cannot use; the message says what to write."""
