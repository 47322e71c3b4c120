"""
Helpers every command-line tool shares: the config file, JSON output, one-sentence errors.

Tools follow ros2cli's shape: ``main(argv=None) -> int``; a user error is one sentence on
stderr and exit code 2; success is 0.
"""

import functools
import json
import math
import os
from pathlib import Path
import sys
from typing import Any, Callable, Sequence, Union

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import load_params_files
from friction_drive_axis.share import config_path

DEFAULT_CONFIG = 'axis_sim.yaml'

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
#: stopped by Ctrl-C / SIGTERM before the work was done (the shell's 128 + SIGINT)
EXIT_INTERRUPTED = 130


def default_config_path() -> Path:
    """Return the shipped simulated-axis parameters file."""
    return config_path(DEFAULT_CONFIG)


def params_paths(paths: Union[None, str, Sequence[str]]) -> list:
    """Return the parameters files to use, in order: the shipped one when none is given."""
    if not paths:
        return [default_config_path()]
    return [Path(paths)] if isinstance(paths, str) else [Path(p) for p in paths]


def load_config(paths: Union[None, str, Sequence[str]]) -> AxisConfig:
    """
    Load one parameters file or several in order (later ones win), or the shipped one.

    :param paths: a path, a list of paths (e.g. ``bringup --params A --params B``) or None.
    """
    return load_params_files(params_paths(paths))


def fail(prog: str, message: str, code: int = EXIT_USAGE) -> int:
    """Print one sentence on stderr and return the exit code to use."""
    print(f'{prog}: {message}', file=sys.stderr)
    return code


def closed_pipe_is_quiet(main: Callable[..., int]) -> Callable[..., int]:
    """
    Wrap a tool's ``main`` so that a reader that stops early (``simulate | head``) ends it quietly.

    The output left unwritten goes to /dev/null (Python would otherwise report the broken pipe
    again at exit), and the exit code is 0: the reader asked for no more.
    """
    @functools.wraps(main)
    def wrapped(*args: Any, **kwargs: Any) -> int:
        try:
            code = main(*args, **kwargs)
            sys.stdout.flush()
            return code
        except BrokenPipeError:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            return EXIT_OK
    return wrapped


def jsonable(value: Any) -> Any:
    """Make a value JSON-safe: NaN and infinities become null, tuples lists, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return value


def dump_json(value: Any) -> str:
    """Serialise to indented, strict JSON (no NaN)."""
    return json.dumps(jsonable(value), indent=2, allow_nan=False)
