"""Demonstrations: recorded motions with their environment, their files and validation."""

from .demonstration import Demonstration, load_demonstrations
from .noise import add_noise
from .validation import ValidationReport

__all__ = ["Demonstration", "ValidationReport", "add_noise", "load_demonstrations"]
