"""
Parameter checks shared by every constructor in the core.

Each check raises :class:`ConfigError` with one line naming the parameter and the rule, so
the command-line tools and nodes can print it as is.
"""

import math

import numpy as np


class ConfigError(ValueError):
    """A parameter breaks a documented rule; the message names both."""


def finite(name, value):
    """Return ``value`` as float, or raise if it is not a finite number."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(value):
        raise ConfigError(f'{name} must be finite, got {value!r}')
    return value


def boolean(name, value):
    """Return ``value`` as bool, or raise unless it is one (True/False, not 0/1 or 'yes')."""
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(f'{name} must be true or false, got {value!r}')
    return bool(value)


def positive(name, value):
    """Return ``value`` as float, or raise unless it is finite and > 0."""
    value = finite(name, value)
    if value <= 0.0:
        raise ConfigError(f'{name} must be > 0, got {value!r}')
    return value


def non_negative(name, value):
    """Return ``value`` as float, or raise unless it is finite and >= 0."""
    value = finite(name, value)
    if value < 0.0:
        raise ConfigError(f'{name} must be >= 0, got {value!r}')
    return value


def in_range(name, value, low, high, *, high_open=False):
    """Return ``value`` as float, or raise unless low <= value <= high (or < high)."""
    value = finite(name, value)
    above = value >= high if high_open else value > high
    if value < low or above:
        bracket = ')' if high_open else ']'
        raise ConfigError(f'{name} must be in [{low}, {high}{bracket}, got {value!r}')
    return value


def positive_int(name, value):
    """Return ``value`` as int, or raise unless it is an integer >= 1."""
    try:
        whole = not isinstance(value, bool) and float(value).is_integer()
    except (TypeError, ValueError, OverflowError):
        whole = False
    if not whole or int(value) < 1:
        raise ConfigError(f'{name} must be an integer >= 1, got {value!r}')
    return int(value)


def _float_array(name, value, shape):
    """Return ``value`` as a float array of the given shape (None: any), or raise."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f'{name} must be numeric, got {value!r}') from None
    if shape is not None and arr.shape != tuple(shape):
        raise ConfigError(f'{name} must have shape {tuple(shape)}, got {arr.shape}')
    return arr


def finite_array(name, value, shape=None):
    """Return ``value`` as a float array, or raise if any entry is not finite."""
    arr = _float_array(name, value, shape)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f'{name} must be finite everywhere, got {value!r}')
    return arr


def bound_array(name, value, shape=None):
    """Return ``value`` as a float array of bounds: finite or +-inf, never NaN."""
    arr = _float_array(name, value, shape)
    if np.any(np.isnan(arr)):
        raise ConfigError(f'{name} must not contain NaN, got {value!r}')
    return arr


def positive_array(name, value, shape=None):
    """Return ``value`` as a float array, or raise unless every entry is finite and > 0."""
    arr = finite_array(name, value, shape)
    if np.any(arr <= 0.0):
        raise ConfigError(f'{name} must be > 0 everywhere, got {value!r}')
    return arr


def positive_definite(name, value, size):
    """Return a symmetric positive-definite matrix (scalar or diagonal allowed)."""
    arr = finite_array(name, value)
    if arr.ndim == 0:
        arr = float(arr) * np.eye(size)
    elif arr.ndim == 1:
        arr = np.diag(arr)
    if arr.shape != (size, size):
        raise ConfigError(f'{name} must be a scalar, a length-{size} diagonal or a '
                          f'{size}x{size} matrix, got shape {arr.shape}')
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=0.0):
        raise ConfigError(f'{name} must be symmetric')
    if np.linalg.eigvalsh(arr).min() <= 0.0:
        raise ConfigError(f'{name} must be positive definite')
    return arr
