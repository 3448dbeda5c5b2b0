"""Demonstrations: recorded motions with their environment, their files and validation."""

from .demonstration import Demonstration, add_noise, load_demonstrations
from .validation import ValidationReport

__all__ = ["Demonstration", "ValidationReport", "add_noise", "load_demonstrations"]
