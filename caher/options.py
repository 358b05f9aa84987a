"""The ``key=value`` command lines of caher-sweep, caher-sweep decide, caher-tune and caher-demos: one parser and
the typed values of their options. Every refusal is an :class:`OptionError`, one line that names the word, the
closest valid one (difflib) and the valid ones. Plain functions of strings that import nothing but difflib: a bad
option is refused before anything heavy loads."""

from __future__ import annotations

HELP = ("-h", "--help", "help")
TRUE, FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


class OptionError(ValueError):
    """Bad input on a command line: printed as one line, exit code 2."""


def did_you_mean(word, choices, n: int = 1) -> str:
    """`` (did you mean X?)`` for the closest of ``choices`` to a mistyped ``word`` (difflib), else ``""``."""
    import difflib

    close = difflib.get_close_matches(str(word), [str(c) for c in choices], n=n, cutoff=0.6)
    return f" (did you mean {' or '.join(close)}?)" if close else ""


def wants_help(argv: list[str]) -> bool:
    return any(a in HELP for a in argv)


def refusal(arg: str, keys, command: str = "", dotted: bool = False, more: str = "") -> OptionError:
    """The one line for a word that is not a known ``key=value``."""
    k, sep, _ = arg.partition("=")
    what = f"unknown option {k!r}" if sep and k else f"{arg!r} is not key=value"
    return OptionError(f"{what}{f' for `{command}`' if command else ''}{did_you_mean(k, keys) if sep else ''}: "
                       f"valid keys are {', '.join(keys)}"
                       + (", or a dotted caher-train override such as train.epochs=3" if dotted else "")
                       + (f" ({more})" if more else ""))


def subcommand(argv: list[str], commands, name: str) -> tuple[str | None, list[str]]:
    """(the first word if it has no ``=``, else None; the words after it), the command one of ``commands``."""
    cmd, rest = (argv[0], argv[1:]) if argv and "=" not in argv[0] else (None, argv)
    if cmd not in commands:
        named = [c for c in commands if c]
        raise OptionError(f"unknown command {cmd!r} for {name}{did_you_mean(cmd, named)}: use one of "
                          f"{', '.join(named)}, or `{name} key=value ...`")
    return cmd, rest


def parse(argv: list[str], keys=None, *, commands=None, name: str = "", dotted: bool = False,
          more: str = "") -> tuple[str | None, dict, list[str]]:
    """(command, options, overrides) of ``key=value`` words: ``options`` every key of ``keys`` (key: default),
    given or its default (the last word wins); with ``commands`` ({command: its keys}, None: the keys with no
    command) a first word without ``=`` names the command, whose keys are read. ``dotted``: a word whose key has a
    dot (``train.epochs=3``) is a Hydra override, passed through in order. ``more``: the refusal's last words."""
    cmd = None
    if commands is not None:
        cmd, argv = subcommand(argv, commands, name)
        keys = commands[cmd]
    opts, overrides = dict(keys), []
    for a in argv:
        k, sep, v = a.partition("=")
        if sep and k in keys:
            opts[k] = v
        elif sep and dotted and "." in k:
            overrides.append(a)
        else:
            raise refusal(a, keys, f"{name} {cmd}" if cmd else "", dotted, more)
    return cmd, opts, overrides


# -- typed values: each returns the value read, or raises OptionError naming key=value and the fix --------
def whole(key: str, value, low: int = 0, eg: str = "") -> int:
    try:
        n = int(value)
    except (TypeError, ValueError):
        n = None
    if n is None or n < low:
        raise OptionError(f"{key}={value}: use a whole number >= {low}" + (f", e.g. {eg}" if eg else ""))
    return n


def number(key: str, value, eg: str = "") -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise OptionError(f"{key}={value}: use a number" + (f", e.g. {eg}" if eg else "")) from None


def boolean(key: str, value) -> bool:
    """A yes/no value; anything else is refused (``dry_run=ture`` must not start anything)."""
    v = str(value).lower()
    if v not in TRUE + FALSE:
        raise OptionError(f"{key}={value}: use true or false{did_you_mean(v, ('true', 'false'))}")
    return v in TRUE


def choice(key: str, value, valid):
    """``value`` if one of ``valid``; None (an option not given) passes."""
    if value is not None and value not in valid:
        raise OptionError(f"{key}={value}: use one of {', '.join(valid)}{did_you_mean(value, valid)}")
    return value


def some_of(key: str, value: str, valid) -> list[str]:
    """The comma-separated items of ``value``, each one of ``valid``."""
    items = [x for x in value.split(",") if x]
    bad = [x for x in items if x not in valid]
    if bad:
        raise OptionError(f"{key}={value}: {bad[0]} is not one of {', '.join(valid)}{did_you_mean(bad[0], valid)}")
    return items
