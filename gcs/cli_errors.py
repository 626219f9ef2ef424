"""What ``fgcs`` says when it cannot run: a bad argument (exit 2, like an invalid config), or a
command of the station's extra run from the light install (exit 1, naming the extra)."""

from __future__ import annotations

from formation.config import ConfigError


class UsageError(ConfigError):
    """A bad argument or a resource it names (not a config's field): said as
    ``error: WHAT: why``, exit status 2 like an invalid config."""

    def __init__(self, source: str, problems: list[tuple[str, str]]) -> None:
        super().__init__(source, problems)
        why = "; ".join(m for _, m in problems)
        self.args = (f"{source}: {why}",)


class MissingExtraError(RuntimeError):
    """A command of the station's web stack run from the light (companion-computer) install."""


WEB = ("fastapi", "uvicorn", "viser")  # fgcs serve, demo, replay --serve
FIGURES = ("matplotlib",)  # fgcs reproduce, report


SWEEP = ("pyarrow", "tqdm")  # fgcs sweep (distributed only with --scheduler)


def needs_station(command: str, modules: tuple[str, ...], extra: str = "station") -> None:
    """Refuse ``command`` with the extra to install when one of ``modules`` is missing."""
    import importlib.util

    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        whose = "the station's" if extra == "station" else f"the {extra}"
        raise MissingExtraError(
            f"`fgcs {command}` needs {whose} extra ({', '.join(missing)} not installed):"
            f" pip install 'formation-gcs[{extra}]'")
